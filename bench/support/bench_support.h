// SPDX-License-Identifier: Apache-2.0
// Shared benchmark inputs: phantoms written once per size into a cache folder.
#pragma once

#include "engine/phantom/phantom.h"

#include <string>

namespace bench_support {

/// The long-bone phantom of n³ voxels (0.5 mm), as written to `<cache>/long-bone-<n>.nii`.
/// Generated on first use; the cache folder is $CTFIX_BENCH_CACHE or /tmp/ctfix-bench.
std::string phantomNifti(int n);
engine::PhantomParams phantomParams(int n);
/// Suggested threshold of those phantoms.
float phantomThreshold();

}  // namespace bench_support
