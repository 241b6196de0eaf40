// @file error.h
// @brief The one exception type decant throws, and argument checks that survive Release.
//
// Every layer throws decant::Error with a message that says what was expected, what was
// found and, where it helps, a hint (pinocchio's PINOCCHIO_CHECK_ARGUMENT_SIZE shape).
// The faces (CLI, C API) catch it at their entry points; nothing else catches it.
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

namespace decant {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A run stopped on request (SIGINT, the C API cancel flag): not a failure of the input.
class Cancelled : public Error {
 public:
  using Error::Error;
};

namespace detail {
template <class... Args>
std::string concat(Args&&... args) {
  std::ostringstream os;
  (os << ... << std::forward<Args>(args));
  return os.str();
}
}  // namespace detail

// Throws decant::Error built from the streamed arguments. Not compiled out in Release.
template <class... Args>
[[noreturn]] void fail(Args&&... args) {
  throw Error(detail::concat(std::forward<Args>(args)...));
}

}  // namespace decant

// DECANT_CHECK(cond, "message parts", ...): a consistency check that stays in Release
// builds (STYLE.md: checks must not vanish in release).
#define DECANT_CHECK(cond, ...)                                                        \
  do {                                                                                 \
    if (!(cond)) ::decant::fail(__VA_ARGS__, " [check `" #cond "` at " __FILE__ ":", \
                                __LINE__, "]");                                        \
  } while (0)
