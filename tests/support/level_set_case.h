// SPDX-License-Identifier: Apache-2.0
// One case of the level-set sweep: a hollow long bone with foramina, generated at a given voxel
// size, cortex, sampling and seed, run through the cut, the level set and hole filling, and
// judged against the phantom's ground truth. The unit tests run a spread subset
// (tests/evolution/level_set_sweep_test.cpp); `level_set_sweep` (tests/evolution/
// level_set_sweep_main.cpp) and scripts/level_set_sweep.py run the whole family.
#pragma once

#include "engine/evolution/outer_front.h"
#include "engine/phantom/phantom.h"
#include "engine/pipeline/pipeline.h"

#include <cstdint>
#include <memory>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

namespace testing_support {

struct LevelSetCase {
    /// "tube": the sweep's bone alone (radius 11 mm, three foramina, soft tissue around);
    /// "long-bone": `ctfix phantom --preset long-bone` with its size scaled so that its
    /// millimetre geometry stays that of the default 128 × 128 × 160 at 0.6 mm.
    std::string family = "tube";
    double voxelMm = 0.5;
    double cortexMm = 3.2;                        ///< tube only
    std::vector<double> foraminaMm{1.0, 1.25, 1.5};  ///< tube only
    std::vector<double> defectsMm;                ///< tube only: wider holes (which δ must not bridge)
    std::vector<double> pitsMm;                   ///< tube only: blind pits this wide, 1.5 mm deep
    engine::PhantomSampling sampling = engine::PhantomSampling::Point;
    std::uint64_t seed = 1;                       ///< noise, sub-voxel placement and the axis' azimuth
    double deltaMm = 2.5;                         ///< δ (tube; long-bone uses its suggestion)
    double tubeRadiusMm = 11.0;
    /// tube only: an eccentric canal, shifted this far towards the middle foramen (220°), so that
    /// the cortex is this much thinner there (and thicker opposite)
    double canalOffsetMm = 0.0;
    bool integerHu = false;
    std::optional<double> normalRadiusMm;         ///< the level set's --normal-radius (default 0.75 δ, 2–4 voxels)
    std::optional<double> resampleMm;             ///< loaded at this voxel size (`--voxel-size`, trilinear)

    std::string name() const;
};

/// For gtest's messages: the case's name.
inline void PrintTo(const LevelSetCase& c, std::ostream* os) { *os << c.name(); }

engine::PhantomParams phantomOf(const LevelSetCase& c);

/// A case's phantom loaded and cut: the volume stages and the cut, ready for the level set.
struct LevelSetScene {
    explicit LevelSetScene(const LevelSetCase& c);
    LevelSetCase input;
    engine::PhantomParams params;
    std::unique_ptr<engine::Phantom> phantom;
    float threshold = 0.0f;
    double deltaMm = 2.5, voxelMm = 1.0;
    engine::VolumeStages volume;
    engine::CutResult cut;
    /// The level set's parameters for this case (δ, the normal radius).
    engine::OuterFrontParams frontParams() const;
};

struct LevelSetVerdict {
    LevelSetCase input;
    int steps = 0;
    bool converged = false;
    int tauMax = 0;
    double speedMm = 0.0;
    double landingMm = 0.0;     ///< farthest the front travels to the outer wall between the planes
    int expectedSteps = 0;      ///< ⌈landing/γ⌉ + τ_max + 1 (the quiet steps that end the run)
    std::size_t canalVoxels = 0, canalLost = 0;  ///< canal voxels between the planes; of those, φ ≥ 0 at the end
    std::size_t frontOnInner = 0;                ///< final front points between the planes on the canal wall
    std::vector<engine::FrontLeak> leaks;
    double erodedFraction = 0.0;                 ///< of M
    double boneWidthMm = 0.0;
    std::vector<std::string> warnings;           ///< warning codes the pipeline gave
    std::size_t components = 0, boundaryLoops = 0, nonManifold = 0;
    long eulerCharacteristic = 0;
    double wallMean = 0.0, wallP99 = 0.0;        ///< voxels
    double coverage = 0.0;
    double boundaryOffPlaneMm = 0.0;             ///< R's boundary vertices: farthest from the nearer plane
    std::size_t selfIntersections = 0;           ///< R's triangle pairs meeting other than in what they share
    std::size_t onCanal = 0, onOtherBone = 0;
    double deepestInCanalMm = 0.0;               ///< R's deepest vertex inside the canal (0: none is)
    engine::WallThickness wall;                  ///< the bone under R, as the engine measures it
    double levelSetSeconds = 0.0, caseSeconds = 0.0;

    /// Every property the sweep asks of a bone whose openings are all narrower than δ; empty
    /// if all hold, else what failed.
    std::string failures() const;
    /// One row of the sweep's table (tab-separated; header()).
    std::string row() const;
    static std::string header();
};

/// `diagnose`: also print, to stderr, where the points that left the inside after the front
/// landed lie (for a run that does not settle).
LevelSetVerdict runLevelSetCase(const LevelSetCase& c, engine::FrontEngine engine = engine::FrontEngine::Sparse,
                                bool diagnose = false);

/// The sweep's grid: voxel 0.25–1.0 mm every 0.05, cortex 1.5 / 2.0 / 2.6 / 3.2 / 4.2 mm, seeds
/// 1–3, point and box sampling; then the long-bone preset at every voxel size and seed.
std::vector<LevelSetCase> fullSweep();

}  // namespace testing_support
