/*
 * LD_PRELOAD shim for linux.uml (User-Mode Linux 6.1) on hosts whose XSAVE area is larger than
 * UML expects (AMX tile state, AVX-512): UML saves the guest's FPU state with
 * PTRACE_GETREGSET(NT_X86_XSTATE) into a buffer that is too small, the host kernel then refuses
 * the matching PTRACE_SETREGSET with EFAULT ("ptrace set fp regs failed, errno = 14") and init
 * dies. Failing the XSTATE regset requests with EIO makes UML fall back to the FXSAVE-only
 * PTRACE_GETFPREGS/SETFPREGS path, which works. The price: only x87/SSE state survives a trap,
 * so the guest must not use AVX (tools/uml_vcan.py turns it off in glibc, numpy and OpenBLAS).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <stdarg.h>
#include <sys/ptrace.h>
#include <sys/types.h>

#define NT_X86_XSTATE_ 0x202
#define PTRACE_GETREGSET_ 0x4204
#define PTRACE_SETREGSET_ 0x4205

long ptrace(enum __ptrace_request req, ...) {
  static long (*real)(int, pid_t, void *, void *);
  va_list ap;
  va_start(ap, req);
  pid_t pid = va_arg(ap, pid_t);
  void *addr = va_arg(ap, void *);
  void *data = va_arg(ap, void *);
  va_end(ap);
  if (((int)req == PTRACE_GETREGSET_ || (int)req == PTRACE_SETREGSET_) &&
      (long)addr == NT_X86_XSTATE_) {
    errno = EIO;
    return -1;
  }
  if (!real) real = (long (*)(int, pid_t, void *, void *))dlsym(RTLD_NEXT, "ptrace");
  return real((int)req, pid, addr, data);
}
