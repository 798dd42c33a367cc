// SPDX-License-Identifier: Apache-2.0
// Include before any ITK header. Debian 12's ITK 5.2 generated itk_compiler_detection.h for GCC
// only: under clang (the sanitizer and fuzzing builds) it stops with "Unsupported compiler".
// While that one header is read, clang is presented as GCC 12 (whose C++ features clang 14 has
// all of); its include guard keeps it from being read again, and the real macros come back.
#pragma once
#if defined(__clang__)
#pragma push_macro("__clang__")
#pragma push_macro("__GNUC__")
#pragma push_macro("__GNUC_MINOR__")
#pragma clang diagnostic push
#pragma clang diagnostic ignored "-Wbuiltin-macro-redefined"
#undef __clang__
#undef __GNUC__
#undef __GNUC_MINOR__
#define __GNUC__ 12
#define __GNUC_MINOR__ 2
#include <itk_compiler_detection.h>
#pragma clang diagnostic pop
#pragma pop_macro("__GNUC_MINOR__")
#pragma pop_macro("__GNUC__")
#pragma pop_macro("__clang__")
#endif
