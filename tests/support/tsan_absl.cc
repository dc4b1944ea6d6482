// ThreadSanitizer and Debian's Abseil: libabsl is not built with TSan, so the
// happens-before of an absl::Mutex (its own atomics and futex) is invisible
// and every guarded field looks raced. This file, linked only into the TSan
// build (scripts/check-tsan.sh), defines the Mutex and CondVar entry points
// our code calls, tells TSan of each acquire and release, and forwards to
// libabsl's own (dlsym RTLD_NEXT). A reader lock counts as the lock.
#include <dlfcn.h>
#include <sanitizer/tsan_interface.h>

#include <cstdio>
#include <cstdlib>

#include "absl/synchronization/mutex.h"

namespace {

template <typename F>
F Real(const char* mangled) {
  void* f = dlsym(RTLD_NEXT, mangled);
  if (f == nullptr) {
    std::fprintf(stderr, "tsan_absl: %s not found in libabsl (another Abseil ABI?)\n", mangled);
    std::abort();
  }
  return reinterpret_cast<F>(f);
}

#define DESAC_ABSL(name) "_ZN4absl7debian3" name

using PlainFn = void (*)(absl::Mutex*);
using TryFn = bool (*)(absl::Mutex*);
using AwaitFn = void (*)(absl::Mutex*, const absl::Condition&);
using AwaitForFn = bool (*)(absl::Mutex*, const absl::Condition&, absl::Duration);
using AwaitUntilFn = bool (*)(absl::Mutex*, const absl::Condition&, absl::Time);
using WaitFn = void (*)(absl::CondVar*, absl::Mutex*);
using WaitForFn = bool (*)(absl::CondVar*, absl::Mutex*, absl::Duration);
using WaitUntilFn = bool (*)(absl::CondVar*, absl::Mutex*, absl::Time);

void Acquired(const void* mu) { __tsan_acquire(const_cast<void*>(mu)); }
void Releasing(const void* mu) { __tsan_release(const_cast<void*>(mu)); }

// libabsl evaluates a waiter's condition under the lock it took inside
// (the waiter after waking, or the thread unlocking): the evaluation is
// bracketed as an acquire and a release of that lock.
struct Guarded {
  const absl::Mutex* mu;
  const absl::Condition* cond;
  static bool Eval(Guarded* g) {
    Acquired(g->mu);
    const bool met = g->cond->Eval();
    Releasing(g->mu);
    return met;
  }
  absl::Condition Wrapped() { return absl::Condition(&Guarded::Eval, this); }
};

}  // namespace

namespace absl {
ABSL_NAMESPACE_BEGIN

void Mutex::Lock() {
  static const PlainFn real = Real<PlainFn>(DESAC_ABSL("5Mutex4LockEv"));
  real(this);
  Acquired(this);
}
void Mutex::Unlock() {
  static const PlainFn real = Real<PlainFn>(DESAC_ABSL("5Mutex6UnlockEv"));
  Releasing(this);
  real(this);
}
void Mutex::ReaderLock() {
  static const PlainFn real = Real<PlainFn>(DESAC_ABSL("5Mutex10ReaderLockEv"));
  real(this);
  Acquired(this);
}
void Mutex::ReaderUnlock() {
  static const PlainFn real = Real<PlainFn>(DESAC_ABSL("5Mutex12ReaderUnlockEv"));
  Releasing(this);
  real(this);
}
bool Mutex::TryLock() {
  static const TryFn real = Real<TryFn>(DESAC_ABSL("5Mutex7TryLockEv"));
  const bool locked = real(this);
  if (locked) Acquired(this);
  return locked;
}
void Mutex::Await(const Condition& cond) {
  static const AwaitFn real = Real<AwaitFn>(DESAC_ABSL("5Mutex5AwaitERKNS0_9ConditionE"));
  Releasing(this);
  Guarded g{this, &cond};
  real(this, g.Wrapped());
  Acquired(this);
}
bool Mutex::AwaitWithTimeout(const Condition& cond, Duration timeout) {
  static const AwaitForFn real =
      Real<AwaitForFn>(DESAC_ABSL("5Mutex16AwaitWithTimeoutERKNS0_9ConditionENS0_8DurationE"));
  Releasing(this);
  Guarded g{this, &cond};
  const bool met = real(this, g.Wrapped(), timeout);
  Acquired(this);
  return met;
}
bool Mutex::AwaitWithDeadline(const Condition& cond, Time deadline) {
  static const AwaitUntilFn real =
      Real<AwaitUntilFn>(DESAC_ABSL("5Mutex17AwaitWithDeadlineERKNS0_9ConditionENS0_4TimeE"));
  Releasing(this);
  Guarded g{this, &cond};
  const bool met = real(this, g.Wrapped(), deadline);
  Acquired(this);
  return met;
}
void Mutex::LockWhen(const Condition& cond) {
  static const AwaitFn real = Real<AwaitFn>(DESAC_ABSL("5Mutex8LockWhenERKNS0_9ConditionE"));
  Guarded g{this, &cond};
  real(this, g.Wrapped());
  Acquired(this);
}
bool Mutex::LockWhenWithTimeout(const Condition& cond, Duration timeout) {
  static const AwaitForFn real =
      Real<AwaitForFn>(DESAC_ABSL("5Mutex19LockWhenWithTimeoutERKNS0_9ConditionENS0_8DurationE"));
  Guarded g{this, &cond};
  const bool met = real(this, g.Wrapped(), timeout);
  Acquired(this);
  return met;
}
bool Mutex::LockWhenWithDeadline(const Condition& cond, Time deadline) {
  static const AwaitUntilFn real =
      Real<AwaitUntilFn>(DESAC_ABSL("5Mutex20LockWhenWithDeadlineERKNS0_9ConditionENS0_4TimeE"));
  Guarded g{this, &cond};
  const bool met = real(this, g.Wrapped(), deadline);
  Acquired(this);
  return met;
}
void CondVar::Wait(Mutex* mu) {
  static const WaitFn real = Real<WaitFn>(DESAC_ABSL("7CondVar4WaitEPNS0_5MutexE"));
  Releasing(mu);
  real(this, mu);
  Acquired(mu);
}
bool CondVar::WaitWithTimeout(Mutex* mu, Duration timeout) {
  static const WaitForFn real = Real<WaitForFn>(DESAC_ABSL("7CondVar15WaitWithTimeoutEPNS0_5MutexENS0_8DurationE"));
  Releasing(mu);
  const bool timed_out = real(this, mu, timeout);
  Acquired(mu);
  return timed_out;
}
bool CondVar::WaitWithDeadline(Mutex* mu, Time deadline) {
  static const WaitUntilFn real = Real<WaitUntilFn>(DESAC_ABSL("7CondVar16WaitWithDeadlineEPNS0_5MutexENS0_4TimeE"));
  Releasing(mu);
  const bool timed_out = real(this, mu, deadline);
  Acquired(mu);
  return timed_out;
}

ABSL_NAMESPACE_END
}  // namespace absl
