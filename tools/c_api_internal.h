// Internal to the C API: the context and the one catch around every entry point.
#pragma once

#include <tbb/task_arena.h>

#include <exception>
#include <memory>
#include <new>
#include <string>

#include "decant.h"
#include "kernels/error.h"

struct decant_context {
  std::string last_error;
  decant_log_fn log = nullptr;
  decant_log_level log_min = DECANT_LOG_INFO;
  void* log_user = nullptr;
  int threads = 0;
  double memory_budget = 0;                // bytes; 0: io::default_memory_budget_bytes()
  std::unique_ptr<tbb::task_arena> arena;  // per context: no process-wide thread control
};

namespace decant::capi {

void log(decant_context* ctx, decant_log_level level, const std::string& msg);
// True if a message at `level` reaches the context's callback (format only then).
bool wants(const decant_context* ctx, decant_log_level level);
decant_status fail(decant_context* ctx, decant_status s, const std::string& msg);

// Runs f inside the context's arena (its thread count), or directly.
template <class F>
void in_arena(decant_context* ctx, F&& f) {
  if (ctx && ctx->arena) ctx->arena->execute(f);
  else f();
}

// Calls f() (returning decant_status), mapping every exception to a status + message.
template <class F>
decant_status guarded(decant_context* ctx, F&& f) {
  if (!ctx) return DECANT_ERROR_NULL_ARGUMENT;
  try {
    const decant_status s = f();
    if (s == DECANT_OK) ctx->last_error.clear();
    return s;
  } catch (const decant::Cancelled& e) {
    return fail(ctx, DECANT_ERROR_CANCELLED, e.what());
  } catch (const decant::Error& e) {
    const std::string m = e.what();
    const bool numerical = m.find("NaN") != std::string::npos || m.find("non-finite") != std::string::npos ||
                           m.find("did not converge") != std::string::npos;
    return fail(ctx, numerical ? DECANT_ERROR_NUMERICAL : DECANT_ERROR_INPUT, m);
  } catch (const std::bad_alloc&) {
    return fail(ctx, DECANT_ERROR_INTERNAL, "out of memory");
  } catch (const std::exception& e) {
    return fail(ctx, DECANT_ERROR_INTERNAL, std::string("internal error: ") + e.what());
  } catch (...) {
    return fail(ctx, DECANT_ERROR_INTERNAL, "internal error: unknown exception");
  }
}

}  // namespace decant::capi
