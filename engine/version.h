// @file version.h
// @brief decant's version, from the CMake project version.
#pragma once

namespace decant {

// "MAJOR.MINOR.PATCH", e.g. "0.1.0".
const char* version_string();
int version_major();
int version_minor();
int version_patch();

}  // namespace decant
