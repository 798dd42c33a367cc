// SPDX-License-Identifier: Apache-2.0
// The shrinking level set of §4 on a sparse narrow band.
//
// State: `inside` = {φ < 0} (a mask), and on the front Z = inside points with an outside
// 6-neighbour, φ and τ (arrays per front leaf; τ valid on Z, φ on Z but its settled points, see
// below; OpenVDB grids are built from them at
// the end and for snapshots). Off the front φ need not be
// stored: an inside point that has never been on the front gained γ per step until it reached
// [−γ, 0) (§4.3, non-front points), so when it joins the front its φ is computed in closed form,
// one float addition per step as the dense evolution does (detail::interiorPhi). Most points
// join the front with that φ already settled in [−γ, 0): theirs is not stored either (`settled`;
// one comparison of the squared distance from the sphere's centre tells, exactly), and their
// first move is a flip. Outside points never come back (F ≥ 0), so they are the background.
//
// A step visits the front leaves only. Every decision reads state t (front topology, χ, normals,
// caps, the point's own τ, bounds kept from earlier counts); φ += F (which no decision reads) in
// the same pass, and the front's topology changes afterwards, so the result does not depend on
// thread count or order. The support of an air point counts air front points in
// its box (alignment holds between air points by definition, see docs/algorithm.md); a front leaf
// with no bone front point within ⌈δ/Δg⌉ therefore has λ = 1 everywhere and moves without
// counting — exactly what the full count would give.
#include "engine/core/dense_mask.h"
#include "engine/core/detail/leaf_bits.h"
#include "engine/core/detail/meeting_for.h"
#include "engine/core/errors.h"
#include "engine/core/mask_ops.h"
#include "engine/core/volume_info.h"
#include "engine/evolution/detail/array_pool.h"
#include "engine/evolution/detail/front_output.h"
#include "engine/evolution/detail/front_rules.h"
#include "engine/evolution/detail/normal_cone.h"
#include "engine/evolution/outer_front.h"

#include <openvdb/tools/Prune.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cmath>
#include <cstring>
#include <cstdlib>
#include <new>
#include <sys/mman.h>
#include <memory>
#include <optional>
#include <iterator>
#include <utility>
#include <vector>

namespace engine {

using detail::BitNeighbourhood;
using detail::Bits;
using detail::leafBits;
using detail::NormalCone;
using detail::ConeVerdict;
using detail::coneOf;
using detail::mergeCones;

namespace {

using MaskLeaf = MaskTree::LeafNodeType;
constexpr int kLeaf = 8;
/// Leaves a W box spans per axis at most: 2K + 1 with K = ⌈k/8⌉ ≤ 3 (k ≤ 24, outer_front_common.cpp).
constexpr int kMaxBoxLeaves = 7;

Bits maskBits(const MaskLeaf* leaf) {
    Bits b;
    for (int x = 0; x < 8; ++x)
        b.w[x] = leaf ? leaf->getValueMask().template getWord<std::uint64_t>(openvdb::Index(x)) : 0;
    return b;
}


/// λ ≥ s as last computed, per front point: valid while the inside set does not change within
/// ⌈δ/Δg⌉ + m voxels, m the normal ball's reach (W, χ and the normals in the box depend on
/// nothing else).
struct SupportCache {
    Bits known{};
    Bits supported{};
};

/// A change at a bone front point q that may take q out of the Ŵ of bone points around it:
/// q left the front (`gone`) or got a new normal.
struct HatEvent {
    Coord q;
    Vec3f before, after;
    bool gone = false;
};

/// A lower bound on |Ŵ(p)| per bone front point p, kept across the steps where the boolean
/// cache is forgotten. Ŵ(p) holds the bone front points q ≠ p of p's box with n(q)·n(p) > α.
/// From one step to the next a q leaves Ŵ(p) only if it leaves the front (a bone point that
/// gave way) or if its normal changes from one aligned with n(p) to one that is not; a point
/// that joins the front can only enter Ŵ(p), and χ and the box are fixed. So the bound is
/// lowered by exactly those events (HatEvent) in p's box, and while it is ≥ ⌈s·|W(p)|⌉, with
/// |W(p)| counted exactly, p is supported without the Ŵ loop. A normal changes only when it is
/// recomputed after a flip within the ball's reach, and each change is an event; the bound of p
/// is dropped when n(p) changes.
struct HatBound {
    std::uint16_t* low = nullptr;  ///< 512 entries (of `LeafArrays`), valid at `known`
    Bits known{};
    /// This leaf's events for the decisions of step `stamp`: the bone points that left the
    /// front (written by step t for t + 1, so double-buffered by parity: they are read while
    /// the next ones are written) and the bone normals that changed (written before the
    /// decisions). Vectors keep their capacity from step to step.
    std::vector<HatEvent> flips[2], normals;
    std::uint32_t flipStamp[2] = {0, 0}, normalStamp = 0;
    /// Set (to the stamp of the step whose decisions read them) on the leaves within K of a
    /// leaf with events, so the others skip looking: normal events by the normals pass, flips
    /// by the decision pass of the step before (by parity, as `flips`).
    std::uint32_t normalsNear = 0, flipsNear[2] = {0, 0};
};

/// Per leaf that has been on the front: its inside leaf (owned by the inside tree), φ and τ, the
/// static inputs as bits, and what one step needs. Kept for the whole evolution, so a step
/// neither gathers leaves from the trees nor hashes their origins.
struct LeafState {
    Coord origin;
    /// Its place in the order of the front's leaves (`active`): Morton order of the origin.
    std::uint64_t spaceKey = 0;
    /// φ and τ of the front points (512 entries each; τ valid at `front` and 0 elsewhere, φ at
    /// `front` & ~`settled`); null while the leaf
    /// holds no front point. Kept here, not in OpenVDB trees: a step would otherwise insert
    /// and remove leaves of two trees one by one (serial); the grids are built at the end.
    /// (The arrays are `LeafArrays`', which outlive the states.)
    float* phi = nullptr;
    std::int16_t* tau = nullptr;  // τ ≤ τ_max ≤ 10 000
    /// The front points whose φ is not stored: they joined the front with their interior φ
    /// settled in [−γ, 0) and have not moved since, so φ = interiorPhi(φ(0), any later step)
    /// (computed only for the outputs), and their first move takes φ to ≥ 0 (φ + γ ≥ 0 in
    /// float), a flip. Most points of the shrinking sphere join settled: they leave the front
    /// at their first move without a φ computed, added or stored. ⊆ `front`.
    Bits settled{};
    MaskLeaf* inside = nullptr;
    Bits chi{}, caps{}, watch{};  ///< χ, C_s ∪ C_e, the watched voxels (static)
    Bits front{};     ///< Z (state t)
    Bits bone{};      ///< Z ∩ χ
    /// Leaves holding bone front points within K leaves (count support in full) and within 2K
    /// (neighbours may ask for n), kept up to date as leaves gain or lose bone front points
    /// (`boneLeaf`): the set changes slowly, so a step touches few counts.
    std::int32_t boneWithinK = 0, boneWithin2K = 0;
    bool boneLeaf = false;
    bool tauZero = false;      ///< τ = 0 on every front point (free leaves skip the reset)
    Vec3f* normals = nullptr;  ///< n of the front points (512 entries), where needed
    Bits normalKnown{};  ///< the entries of `normals` still valid (the inside within the ball's reach unchanged)
    /// Cones of the normals of the air [0] and bone [1] front points, made when a normal was
    /// last computed here: points joining the front always get a new normal, so the cones
    /// bound every front point of the leaf (some that have left it too).
    NormalCone cones[2];
    SupportCache cache;  ///< λ ≥ s of earlier steps
    HatBound hat;        ///< lower bounds on |Ŵ| of bone front points
    Bits move{};      ///< F = γ
    Bits flipped{};   ///< left the inside this step
    std::uint16_t boneCount = 0;  ///< |Z ∩ χ| here, as last marked
    std::uint32_t waiting = 0, counted = 0;
};

/// The states' arrays of 512 entries: leaves join the front on one thread and leave it on
/// either, so they come from pools, not from malloc (see ArrayPool).
struct LeafArrays {
    detail::ArrayPool<float, 512> phi;
    detail::ArrayPool<std::int16_t, 512> tau;
    detail::ArrayPool<Vec3f, 512> normals;
    detail::ArrayPool<std::uint16_t, 512> low;
};

/// A fixed number of leaf states (~1 KB each), default-constructed in parallel up front: one per
/// inside leaf. The front sweeps through nearly all of them as the sphere shrinks (31.7 k of
/// 32.1 k on the 512³ phantom), so this costs little memory beyond what handing them out one
/// by one would, and the first touch of their pages (page faults, ~10 µs each on a virtual
/// machine) is spread over the threads instead of falling on the serial join. States never move.
class LeafStates {
public:
    explicit LeafStates(std::size_t capacity) : mCapacity(capacity), mBytes(roundUp(capacity * sizeof(LeafState))) {
        // In 2 MiB pages where the kernel allows it (madvise mode): 32 k states are ~8 000
        // small-page faults, 16 huge ones.
        void* p = std::aligned_alloc(kHugePage, mBytes);
        if (!p) throw std::bad_alloc();
#ifdef MADV_HUGEPAGE
        ::madvise(p, mBytes, MADV_HUGEPAGE);  // advice only: ignored where unsupported
#endif
        mData = static_cast<LeafState*>(p);
        tbb::parallel_for(std::size_t(0), capacity, [&](std::size_t i) { new (mData + i) LeafState(); });
    }
    ~LeafStates() { release(); }
    /// Destroys every state and frees their memory (the object holds none after it).
    void release() {
        if (!mData) return;
        tbb::parallel_for(std::size_t(0), mCapacity, [&](std::size_t i) { mData[i].~LeafState(); });
        std::free(mData);
        mData = nullptr;
        mCapacity = mSize = 0;
    }
    LeafStates(const LeafStates&) = delete;
    LeafStates& operator=(const LeafStates&) = delete;
    /// The next unused state.
    LeafState& add() {
        ENGINE_ASSERT(mSize < mCapacity, "level set: more front leaves than inside leaves");
        return mData[mSize++];
    }
    std::size_t size() const { return mSize; }
    std::size_t capacity() const { return mCapacity; }
    LeafState& operator[](std::size_t i) { return mData[i]; }
    const LeafState& operator[](std::size_t i) const { return mData[i]; }
    const LeafState* begin() const { return mData; }
    const LeafState* end() const { return mData + mSize; }

private:
    static constexpr std::size_t kHugePage = std::size_t(2) << 20;
    static std::size_t roundUp(std::size_t n) { return std::max(kHugePage, (n + kHugePage - 1) / kHugePage * kHugePage); }
    std::size_t mCapacity, mBytes, mSize = 0;
    LeafState* mData = nullptr;
};

/// What φ of a front point is, where a leaf state does not store it (`settled`).
struct SettledPhi {
    const InitialSphere& sphere;
    double h;
    const detail::InteriorPhi& interior;
    int step;  ///< the current step (≥ the step at which each settled point joined)
    float operator()(const Coord& c) const {
        return interior(detail::initialPhi(sphere.centre, sphere.radiusVoxels, h, c), step);
    }
};

/// The front points with their φ and τ, from the leaf states (for the outputs and snapshots),
/// leaf by leaf in parallel into their places (a prefix sum of the leaves' counts).
detail::FrontValues frontValues(const LeafStates& leaves, const SettledPhi& settledPhi) {
    std::vector<std::size_t> start(leaves.size() + 1, 0);
    tbb::parallel_for(std::size_t(0), leaves.size(), [&](std::size_t l) {
        const LeafState& st = leaves[l];
        std::size_t n = 0;
        if (st.phi)
            for (const std::uint64_t w : st.front.w) n += std::size_t(__builtin_popcountll(w));
        start[l + 1] = n;
    });
    for (std::size_t l = 0; l < leaves.size(); ++l) start[l + 1] += start[l];
    detail::FrontValues values;
    values.points.resize(start.back());
    tbb::parallel_for(std::size_t(0), leaves.size(), [&](std::size_t l) {
        const LeafState& st = leaves[l];
        if (!st.phi) return;
        std::size_t at = start[l];
        for (int x = 0; x < 8; ++x)
            for (std::uint64_t b = st.front.w[x]; b; b &= b - 1) {
                const int bit = __builtin_ctzll(b), i = (x << 6) | bit;
                const Coord c = st.origin + Coord(x, bit >> 3, bit & 7);
                const float phi = (st.settled.w[x] >> bit) & 1u ? settledPhi(c) : st.phi[std::size_t(i)];
                values.points[at++] = {c, {phi, st.tau[std::size_t(i)]}};
            }
    });
    return values;
}

FrontSnapshot snapshotOf(const openvdb::GridBase& like, const MaskGrid& inside, const LeafStates& leaves,
                         const SettledPhi& settledPhi, double h, int step) {
    char phiName[32], tauName[32];
    std::snprintf(phiName, sizeof phiName, "phi_%04d", step);
    std::snprintf(tauName, sizeof tauName, "tau_%04d", step);
    const detail::FrontOutput out = detail::buildFrontOutput(like, inside, frontValues(leaves, settledPhi), float(h), step,
                                                             phiName, tauName);
    return {step, out.phi, out.tau};
}

/// Morton (Z-order) key of a leaf origin: leaves near in space are near in this order, so the
/// contiguous parts of the front that the passes hand to the threads are compact in space.
/// Leaf coordinates (voxel / 8) in [−2²⁰, 2²⁰) per axis, voxel indices within ±8 million.
inline std::uint64_t mortonKey(const Coord& origin) {
    const auto spread = [](std::uint64_t v) {  // bit i of v to bit 3i (21 bits)
        v &= 0x1fffff;
        v = (v | v << 32) & 0x1f00000000ffffull;
        v = (v | v << 16) & 0x1f0000ff0000ffull;
        v = (v | v << 8) & 0x100f00f00f00f00full;
        v = (v | v << 4) & 0x10c30c30c30c30c3ull;
        v = (v | v << 2) & 0x1249249249249249ull;
        return v;
    };
    const auto leafCoord = [](int v) {
        const std::int64_t c = std::int64_t(v >> 3) + (std::int64_t(1) << 20);
        ENGINE_ASSERT(c >= 0 && c < (std::int64_t(1) << 21), "level set: a leaf outside the Morton key's range");
        return std::uint64_t(c);
    };
    return spread(leafCoord(origin.x())) << 2 | spread(leafCoord(origin.y())) << 1 | spread(leafCoord(origin.z()));
}

/// Leaf cell → inside leaf and leaf state, over the box of the initial inside set (plus a
/// margin of empty cells so neighbour look-ups need no special case at its border).
class LeafIndex {
public:
    LeafIndex(const CoordBBox& voxels, int margin) {
        mLo = Coord((voxels.min().x() >> 3) - margin, (voxels.min().y() >> 3) - margin, (voxels.min().z() >> 3) - margin);
        const Coord hi((voxels.max().x() >> 3) + margin, (voxels.max().y() >> 3) + margin, (voxels.max().z() >> 3) + margin);
        mN = hi - mLo + Coord(1);
        const std::size_t cells = std::size_t(mN.x()) * std::size_t(mN.y()) * std::size_t(mN.z());
        mInside.assign(cells, nullptr);
        mSlot.assign(cells, -1);
        mFront.assign(cells, nullptr);
        mBone.assign(cells, 0);
        mFlips.assign(cells, FlipBox{});
    }
    /// The local box of a leaf's flips of step `stamp` (for the invalidation, which asks it of
    /// the leaves around each leaf with caches).
    struct FlipBox {
        std::uint32_t stamp = 0;
        std::int8_t lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
    };
    void setFlipBox(const Coord& origin, std::uint32_t stamp, const Coord& lo, const Coord& hi) {
        FlipBox& f = mFlips[std::size_t(cell(origin))];
        f.stamp = stamp;
        for (int a = 0; a < 3; ++a) {
            f.lo[a] = std::int8_t(lo[a]);
            f.hi[a] = std::int8_t(hi[a]);
        }
    }
    /// The flip box of the leaf at `origin` if it flipped points at step `stamp`, else null.
    const FlipBox* flipBoxAt(const Coord& origin, std::uint32_t stamp) const {
        const std::int64_t c = cell(origin);
        return c < 0 || mFlips[std::size_t(c)].stamp != stamp ? nullptr : &mFlips[std::size_t(c)];
    }
    /// Cell of a leaf origin, or −1 outside the box.
    std::int64_t cell(const Coord& origin) const {
        const int x = (origin.x() >> 3) - mLo.x(), y = (origin.y() >> 3) - mLo.y(), z = (origin.z() >> 3) - mLo.z();
        if (x < 0 || y < 0 || z < 0 || x >= mN.x() || y >= mN.y() || z >= mN.z()) return -1;
        return (std::int64_t(x) * mN.y() + y) * mN.z() + z;
    }
    MaskLeaf*& inside(std::int64_t c) { return mInside[std::size_t(c)]; }
    const MaskLeaf* insideAt(const Coord& origin) const {
        const std::int64_t c = cell(origin);
        return c < 0 ? nullptr : mInside[std::size_t(c)];
    }
    std::int32_t& slot(std::int64_t c) { return mSlot[std::size_t(c)]; }
    /// The state of a leaf while it holds front points (φ and τ arrays), else null; and whether
    /// it holds bone front points. Copies kept here, next to the slots, because the decisions
    /// and the joins ask them of the 27–125 leaves around each leaf: one read of a compact
    /// array each, not a cache miss on a ~1 KB state.
    void setFront(const Coord& origin, const LeafState* st) { mFront[std::size_t(cell(origin))] = st; }
    const LeafState* frontAt(const Coord& origin) const {
        const std::int64_t c = cell(origin);
        return c < 0 ? nullptr : mFront[std::size_t(c)];
    }
    void setBone(const Coord& origin, bool bone) { mBone[std::size_t(cell(origin))] = bone; }
    bool boneAt(const Coord& origin) const {
        const std::int64_t c = cell(origin);
        return c >= 0 && mBone[std::size_t(c)];
    }
    std::int32_t slotAt(const Coord& origin) const {
        const std::int64_t c = cell(origin);
        return c < 0 ? -1 : mSlot[std::size_t(c)];
    }

private:
    Coord mLo, mN;
    std::vector<MaskLeaf*> mInside;
    std::vector<std::int32_t> mSlot;
    std::vector<const LeafState*> mFront;
    std::vector<std::uint8_t> mBone;
    std::vector<FlipBox> mFlips;
};

/// Wall time per phase, summed over the steps: `lap(i)` charges the time since the last lap.
class PhaseClock {
public:
    explicit PhaseClock(std::vector<const char*> names) : mNames(std::move(names)), mSeconds(mNames.size(), 0.0) {}
    void lap(std::size_t phase) {
        const auto now = std::chrono::steady_clock::now();
        mSeconds[phase] += std::chrono::duration<double>(now - mLast).count();
        mLast = now;
    }
    std::vector<std::pair<std::string, double>> result() const {
        std::vector<std::pair<std::string, double>> out;
        for (std::size_t i = 0; i < mNames.size(); ++i) out.emplace_back(mNames[i], mSeconds[i]);
        return out;
    }

private:
    std::vector<const char*> mNames;
    std::vector<double> mSeconds;
    std::chrono::steady_clock::time_point mLast = std::chrono::steady_clock::now();
};
/// A leaf and its six face neighbours: the offsets of their origins (0: the leaf; 1…6: −x, +x,
/// −y, +y, −z, +z).
const Coord kSide[7] = {Coord(0), Coord(-kLeaf, 0, 0), Coord(kLeaf, 0, 0), Coord(0, -kLeaf, 0),
                        Coord(0, kLeaf, 0), Coord(0, 0, -kLeaf), Coord(0, 0, kLeaf)};
enum Phase : std::size_t { kSetup, kNormals, kDecide, kInvalidate, kTopology, kJoinBits, kJoinStates, kJoinPoints, kJoin, kOutput };

/// The inside bits of a leaf (zero where there is no inside leaf).
Bits insideBits(const LeafIndex& index, const Coord& origin) { return maskBits(index.insideAt(origin)); }

/// out[i·L + l] = Σ_{j < w} in[(i + j)·L + l] for i in [0, 8) and the L lanes l, as sliding
/// sums (in holds 7 + w blocks of L lanes).
template <int L>
void windowSums(const std::uint32_t* in, int w, std::uint32_t* out) {
    std::uint32_t acc[L] = {};
    for (int j = 0; j < w; ++j)
        for (int l = 0; l < L; ++l) acc[l] += in[j * L + l];
    for (int l = 0; l < L; ++l) out[l] = acc[l];
    for (int i = 1; i < kLeaf; ++i)
        for (int l = 0; l < L; ++l) {
            acc[l] = acc[l] + in[(i + w - 1) * L + l] - in[(i - 1) * L + l];
            out[i * L + l] = acc[l];
        }
}

/// |row set ∩ box| for all 512 voxels of a leaf at once, the box of half-width k around each:
/// `rows[bx·span + by]` (span = 8 + 2k) holds, at bit j, local z = j − k of the row
/// (bx − k, by − k). Window sums along z (one popcount per row and z), then y, then x, as
/// sliding sums; `col` and `slide` are scratch (span²·8 and span·64 entries). The same
/// numbers as counting each box row by row, at a fraction of the cost when many of a leaf's
/// points are counted.
void leafBoxCounts(const std::uint64_t* rows, int k, std::uint32_t* col, std::uint32_t* slide, std::uint32_t* out) {
    const int span = kLeaf + 2 * k, w = 2 * k + 1;
    const std::uint64_t window = (std::uint64_t(1) << w) - 1;
    for (int r = 0; r < span * span; ++r) {
        std::uint32_t* c = col + std::size_t(r) * 8;
        if (!rows[r]) {  // most rows of a surface's box are empty (and of its bone part, more)
            std::memset(c, 0, 8 * sizeof *c);
            continue;
        }
        for (int z = 0; z < kLeaf; ++z) c[z] = std::uint32_t(__builtin_popcountll(rows[r] & (window << z)));
    }
    // Along y, then x, as sliding sums; the innermost loops run over the z (then y, z) lanes.
    for (int bx = 0; bx < span; ++bx) windowSums<8>(col + std::size_t(bx) * std::size_t(span) * 8, w, slide + bx * 64);
    windowSums<64>(slide, w, out);
}

/// Buffers of the decision pass, for boxes of span = 8 + 2k voxels a side.
struct DecisionScratch {
    explicit DecisionScratch(int span)
        : rowF(std::size_t(span * span)), rowB(std::size_t(span * span)),
          rowNormals(std::size_t(span) * std::size_t(span) * std::size_t(kMaxBoxLeaves)), col(std::size_t(span * span * 8)),
          slide(std::size_t(span * 64)), sumF(512), sumB(512), filledF(std::size_t(span)), filledB(std::size_t(span)),
          filledA(std::size_t(span)) {}
    /// Rows of the W boxes: for local (x, y) in [−k, 8+k), the front / bone-front bits of z in
    /// [−k, 8+k) as one word.
    std::vector<std::uint64_t> rowF, rowB;
    /// Per row of the W boxes, where the normals of each leaf it crosses along z are: entry
    /// `kMaxBoxLeaves·(x·span + y) + K + lz` points at n of that leaf's row (8 entries, z = 0…7),
    /// set with the row's bits (only read where the row has a front bit, so never stale). A
    /// candidate's normal is read in place: copying the box's normals into one array cost ~19 %
    /// of the decisions on the 512³ phantom.
    std::vector<const Vec3f*> rowNormals;
    /// |W ∪ {p}| and its bone part for every point of a leaf with many points to count, and
    /// the scratch of leafBoxCounts.
    std::vector<std::uint32_t> col, slide, sumF, sumB;
    /// Per box x, bit y: the row (x, y) holds a front point (F), a bone front point (B), an air
    /// front point (A): the loops over a box's rows visit only those (a front is a sheet, so
    /// many rows of its boxes are empty).
    std::vector<std::uint64_t> filledF, filledB, filledA;
};

/// The ball of detail::NormalBall laid out for InsideRows: per row, its place relative to the
/// point's row, the shift and mask of its window, and for windows of up to 9 bits a table of
/// (count, Σ (j − hz)) by window value, packed as (sum << 8) | count.
struct BallRows {
    struct Row {
        int offset;  ///< dx·24 + dy in InsideRows::row
        int shift;   ///< 8 − hz
        std::uint32_t mask;
        int dx, dy, hz;
        const std::int32_t* table;  ///< null for windows wider than 2·kTableHz + 1 bits
    };
    static constexpr int kTableHz = 4;  ///< windows of 2·4 + 1 = 9 bits
    std::vector<Row> rows;
    std::vector<std::int32_t> tables[kTableHz + 1];
    explicit BallRows(const detail::NormalBall& ball) {
        for (int hz = 0; hz <= kTableHz; ++hz) {
            const int width = 2 * hz + 1;
            tables[hz].resize(std::size_t(1) << width);
            for (std::uint32_t w = 0; w < (1u << width); ++w) {
                int count = 0, centred = 0;
                for (int j = 0; j < width; ++j)
                    if ((w >> j) & 1u) ++count, centred += j - hz;
                tables[hz][w] = std::int32_t(centred * 256 + count);
            }
        }
        for (const auto& r : ball.rows)
            rows.push_back({r.dx * 24 + r.dy, 8 - r.hz, (2u << (2 * r.hz)) - 1u, r.dx, r.dy, r.hz,
                            r.hz <= kTableHz ? tables[r.hz].data() : nullptr});
    }
};

/// The inside bits of a leaf and a rim of up to 8 voxels as rows along z: `row[x + 8][y + 8]`
/// holds, at bit z + 8, the voxel (x, y, z) for x, y, z in [−8, 16). The ball gradient of a point
/// (detail::NormalBall) is then one window of each of its rows, its popcount and the popcounts of
/// its bit planes: the same integers as testing the ball's offsets one by one.
struct InsideRows {
    std::uint32_t row[24][24];
    /// The rows (lx, ly) for lx in [x0, x1], ly in [y0, y1] (local coordinates, within 8 voxels
    /// of the leaf), from `insideAt(origin)`, the inside leaf at a leaf origin (null: none).
    /// Only the rows the points to compute read: a leaf often has a few such points.
    template <typename InsideAt>
    void load(const InsideAt& insideAt, const Coord& o, int x0, int x1, int y0, int y1) {
        const MaskLeaf* leaves[3][3][3];
        bool fetched[3][3] = {};
        for (int lx = x0; lx <= x1; ++lx)
            for (int ly = y0; ly <= y1; ++ly) {
                const int a = (lx + 8) >> 3, b = (ly + 8) >> 3, wx = lx & 7, sy = (ly & 7) * 8;
                if (!fetched[a][b]) {
                    for (int c = 0; c < 3; ++c) leaves[a][b][c] = insideAt(o + Coord((a - 1) * 8, (b - 1) * 8, (c - 1) * 8));
                    fetched[a][b] = true;
                }
                std::uint32_t r = 0;
                for (int c = 0; c < 3; ++c)
                    if (const MaskLeaf* leaf = leaves[a][b][c])
                        r |= (std::uint32_t(leaf->getValueMask().template getWord<std::uint64_t>(openvdb::Index(wx)) >> sy) & 0xffu)
                             << (8 * c);
                row[lx + 8][ly + 8] = r;
            }
    }
    /// g = Σ over the offsets d of the ball with p + d inside of d, p = (x, y, z) in the leaf.
    void gradient(const BallRows& ball, int x, int y, int z, int g[3]) const {
        const std::uint32_t* base = &row[x + 8][y + 8];
        int gx = 0, gy = 0, gz = 0;
        for (const BallRows::Row& r : ball.rows) {
            // Bit j of w is z − hz + j, j in [0, 2hz].
            const std::uint32_t w = (base[r.offset] >> (z + r.shift)) & r.mask;
            if (!w) continue;
            int count, centred;  // the set bits, and Σ (j − hz) over them
            if (r.table) {
                const std::int32_t v = r.table[w];
                count = v & 0xff;
                centred = v >> 8;
            } else {
                count = __builtin_popcount(w);
                // Σ j over the set bits, from the bit planes of j (j < 17 < 32).
                const int sumJ = __builtin_popcount(w & 0xaaaaaaaau) + 2 * __builtin_popcount(w & 0xccccccccu) +
                                 4 * __builtin_popcount(w & 0xf0f0f0f0u) + 8 * __builtin_popcount(w & 0xff00ff00u) +
                                 16 * __builtin_popcount(w & 0xffff0000u);
                centred = sumJ - r.hz * count;
            }
            gx += r.dx * count;
            gy += r.dy * count;
            gz += centred;
        }
        g[0] = gx;
        g[1] = gy;
        g[2] = gz;
    }
};

/// Z of the leaf at o: inside points with a face neighbour outside.
Bits frontBitsAt(const LeafIndex& index, const Coord& o) {
    BitNeighbourhood nb;
    nb.loadFacesWith([&](const Coord& c) { return insideBits(index, c); }, o);
    Bits all = nb.nb[1][1][1], n;
    Bits interior = all;
    for (int d = 0; d < 6; ++d) {
        nb.neighbour(d, n);
        for (int x = 0; x < 8; ++x) interior.w[x] &= n.w[x];
    }
    for (int x = 0; x < 8; ++x) all.w[x] &= ~interior.w[x];
    return all;
}

}  // namespace

OuterFrontResult evolveOuterFront(const FrontInputs& in, const OuterFrontParams& params, Progress& progress) {
    detail::checkInputs(in);
    PhaseClock clock({"setup", "normals", "decisions", "invalidation", "topology",
                      "join: front bits", "join: states", "join: new points", "join: active list", "output"});
    const double h = uniformVoxelSize(*in.chi, "level set");
    const CoordBBox volume = volumeIndexBox(*in.chi);
    OuterFrontResult result;
    result.sphere = initialSphere(in);
    result.params = resolve(params, h, result.sphere.radiusVoxels * h);
    const ResolvedFrontParams& rp = result.params;
    const float gamma = float(rp.speedMm);
    const float alpha = float(rp.normalAlignment);
    const double acosAlpha = std::acos(double(alpha));
    const int k = rp.boxHalfWidth;
    const int K = (k + kLeaf - 1) / kLeaf;  // neighbour leaves a W box can reach
    // n(p) reads the inside within the ball's reach m of p; front membership within 1 ≤ m. So
    // λ(p) (front, χ and n of the points of its box) depends on the inside within k + m of p.
    const detail::NormalBall ball(rp.normalRadiusVoxels);
    const BallRows ballRows(ball);
    const int m = ball.reach;
    const int R = (k + m + kLeaf - 1) / kLeaf;  // leaves within which a flip matters
    const InitialSphere& sphere = result.sphere;
    ProgressScope scope(progress, "level set");

    // Initial inside: the sphere ∩ volume, voxel by voxel with the float φ(0) < 0 of the rule.
    auto inside = emptyMaskLike(*in.chi, "inside");
    CoordBBox box;
    {
        const double reach = sphere.radiusVoxels + 1.0;
        box = CoordBBox(Coord::floor(sphere.centre - Vec3d(reach)), Coord::ceil(sphere.centre + Vec3d(reach)));
        box.intersect(volume);
        // Per row (x, y) of the box, the run of z with φ(0) < 0 (exact, see sphereRowRun).
        const int nx = box.dim().x(), ny = box.dim().y();
        std::vector<detail::ZRun> runs(std::size_t(nx) * std::size_t(ny));
        tbb::parallel_for(0, nx, [&](int i) {
            for (int j = 0; j < ny; ++j)
                runs[std::size_t(i) * std::size_t(ny) + std::size_t(j)] =
                    detail::sphereRowRun(sphere.centre, sphere.radiusVoxels, h, box.min().x() + i, box.min().y() + j,
                                         box.min().z(), box.max().z(), sphere.radiusVoxels + 1.0,
                                         [](float v) { return v < 0.0f; });
        });
        const std::vector<Coord> origins = detail::leafOrigins(box);
        std::vector<MaskLeaf*> made(origins.size(), nullptr);
        tbb::parallel_for(std::size_t(0), origins.size(), [&](std::size_t i) {
            const Coord o = origins[i];
            Bits b{};
            for (int x = 0; x < kLeaf; ++x)
                for (int y = 0; y < kLeaf; ++y) {
                    const int gx = o.x() + x - box.min().x(), gy = o.y() + y - box.min().y();
                    if (gx < 0 || gy < 0 || gx >= nx || gy >= ny) continue;
                    const detail::ZRun r = runs[std::size_t(gx) * std::size_t(ny) + std::size_t(gy)];
                    const int lo = std::max(r.lo, o.z()) - o.z(), hi = std::min(r.hi, o.z() + kLeaf - 1) - o.z();
                    if (lo > hi) continue;
                    b.w[x] |= detail::zRunBits(lo, hi) << (8 * y);
                }
            if (!b.any()) return;
            auto* leaf = new MaskLeaf(o, false, false);
            for (int x = 0; x < 8; ++x) leaf->getValueMask().template getWord<std::uint64_t>(openvdb::Index(x)) = b.w[x];
            made[i] = leaf;
        });
        for (auto* leaf : made)
            if (leaf) inside->tree().addLeaf(leaf);
    }
    // The inside only loses points: its leaves (never tiles) are fixed from now on.
    LeafIndex index(box, 2 * K + R + 1);
    for (auto it = inside->tree().beginLeaf(); it; ++it) index.inside(index.cell(it->origin())) = &*it;

    // At most one state per inside leaf (states are made for inside leaves only, once each).
    std::optional<LeafArrays> arrays{std::in_place};  // before `leaves`: their arrays are its
    LeafStates leaves(inside->tree().leafCount());
    const detail::InteriorPhi interiorPhi(gamma);
    const MaskTree& chiTree = in.chi->tree();

    // fn(origin, withinK) for the leaf cells within 2K leaves of leaf `o` (the reach of a
    // leaf's boneWithin2K), withinK: also within K (boneWithinK).
    const auto forCellsWithin2K = [&](const Coord& o, const auto& fn) {
        for (int dx = -2 * K; dx <= 2 * K; ++dx)
            for (int dy = -2 * K; dy <= 2 * K; ++dy)
                for (int dz = -2 * K; dz <= 2 * K; ++dz)
                    fn(o + Coord(dx * kLeaf, dy * kLeaf, dz * kLeaf), std::abs(dx) <= K && std::abs(dy) <= K && std::abs(dz) <= K);
    };
    // `st` becomes (or stops being) a leaf with bone front points: ±1 to the counts of the
    // states within 2K leaves. A state made later counts its neighbours itself (joinFront).
    const auto countBoneLeaf = [&](LeafState& st, bool bone) {
        st.boneLeaf = bone;
        index.setBone(st.origin, bone);
        const std::int32_t d = bone ? 1 : -1;
        forCellsWithin2K(st.origin, [&](const Coord& c, bool withinK) {
            const std::int32_t t = index.slotAt(c);
            if (t < 0) return;
            LeafState& n = leaves[std::size_t(t)];
            __atomic_fetch_add(&n.boneWithin2K, d, __ATOMIC_RELAXED);
            if (withinK) __atomic_fetch_add(&n.boneWithinK, d, __ATOMIC_RELAXED);
        });
    };
    // Z ∩ χ of a front leaf, once its front is that of the next state; a leaf that gains or
    // loses bone front points adds ±1 to the counts of the leaves around it (relaxed atomic
    // additions: the same sums in any order). Returns the change of |Z ∩ χ| of the leaf.
    const auto markBone = [&](LeafState& st) {
        std::uint32_t n = 0;
        bool any = false;
        for (int x = 0; x < 8; ++x) {
            st.bone.w[x] = st.front.w[x] & st.chi.w[x];
            n += std::uint32_t(__builtin_popcountll(st.bone.w[x]));
            any |= st.bone.w[x] != 0;
        }
        if (any != st.boneLeaf) countBoneLeaf(st, any);
        const std::int64_t change = std::int64_t(n) - std::int64_t(st.boneCount);
        st.boneCount = std::uint16_t(n);
        return change;
    };
    // |Z ∩ χ| of state t, kept up to date by the changes markBone returns.
    std::atomic<std::int64_t> boneTotal{0};
    // The leaves among `origins` (all whose front may have changed) after a change of the
    // inside: front leaves get their state, and φ and τ arrays if they had none; new front
    // points get φ(step) in closed form and τ = 0; leaves whose front emptied drop their arrays
    // and caches; Z ∩ χ is marked. Returns the next state's front leaves in Morton order:
    // `active` (the current ones, in Morton order) without the emptied, with the new.
    // One parallel pass to find what each leaf needs, a serial one that hands out slots for
    // new states in the order of `origins` (a deterministic order, so the result does not
    // depend on threads), one parallel pass that does the rest.
    struct Touch {
        std::int32_t slot;
        std::uint32_t at;  ///< position in origins
        std::uint8_t need;
    };
    std::vector<Bits> fronts;
    std::vector<std::uint8_t> needs, sides;
    std::vector<Coord> sideOrigins;  // per front leaf that reports changed leaves: its origin (read serially after the pass)
    std::vector<std::int32_t> slotOf;
    std::vector<std::array<std::int32_t, 2>> boneNear;  // a new state's bone leaves within 2K, K
    std::vector<Touch> touched;
    std::vector<std::int32_t> joined;
    std::vector<std::uint8_t> emptied(leaves.capacity(), 0);  // per slot: its front emptied now
    // Per slot: its state's spaceKey, for the serial merge of the front (a compact array that
    // only that serial part writes, not ~1 KB states the threads have just written).
    std::vector<std::uint64_t> keyOf(leaves.capacity(), 0);
    std::vector<std::uint8_t> listed(leaves.capacity(), 0);  // per slot: in this join's list already
    const auto joinFront = [&](const std::vector<Coord>& origins, int step, const std::vector<std::int32_t>& active) {
        enum : std::uint8_t { kTouch = 1, kGrow = 2, kNew = 4 };
        fronts.assign(origins.size(), Bits{});
        needs.assign(origins.size(), 0);
        slotOf.resize(origins.size());
        boneNear.resize(origins.size());
        // Per origin: its front bits and what it needs — a state (kNew), φ and τ arrays (kGrow),
        // a visit (kTouch); for a new state, the bone leaves around it now (the marks of this
        // pass's state: nothing changes them before the last pass).
        const auto frontOf = [&](std::size_t i) {
            const std::int64_t c = index.cell(origins[i]);
            if (c < 0 || !index.inside(c)) return;
            fronts[i] = frontBitsAt(index, origins[i]);
            const bool any = fronts[i].any();
            const std::int32_t s = index.slot(c);
            slotOf[i] = s;
            const bool on = index.frontAt(origins[i]) != nullptr;
            needs[i] = std::uint8_t((s < 0 && any ? kNew : 0) | (!on && any ? kGrow : 0) | (on || any ? kTouch : 0));
            if (!(needs[i] & kNew)) return;
            std::array<std::int32_t, 2> n{0, 0};
            forCellsWithin2K(origins[i], [&](const Coord& c, bool withinK) {
                if (!index.boneAt(c)) return;
                ++n[0];
                if (withinK) ++n[1];
            });
            boneNear[i] = n;
        };
        detail::meetingFor(origins.size(), 16, [&](const tbb::blocked_range<std::size_t>& range) {
            for (std::size_t i = range.begin(); i != range.end(); ++i) frontOf(i);
        });
        if (step > 0) clock.lap(kJoinBits);
        touched.clear();
        for (std::size_t i = 0; i < origins.size(); ++i) {
            const std::uint8_t need = needs[i];
            if (!need) continue;
            std::int32_t s = slotOf[i];
            if (need & kNew) {
                const std::int64_t c = index.cell(origins[i]);
                ENGINE_ASSERT(index.slot(c) < 0, "level set: a new front leaf listed twice in one join");
                s = std::int32_t(leaves.size());
                LeafState& st = leaves.add();
                index.slot(c) = s;
                st.origin = origins[i];
                st.spaceKey = mortonKey(origins[i]);
                keyOf[std::size_t(s)] = st.spaceKey;
                st.inside = index.inside(c);
                st.boneWithin2K = boneNear[i][0];
                st.boneWithinK = boneNear[i][1];
            }
            // Each leaf once: two entries for one state would be two tasks on it in the next pass.
            ENGINE_ASSERT(!listed[std::size_t(s)], "level set: a front leaf listed twice in one join");
            listed[std::size_t(s)] = 1;
            touched.push_back({s, std::uint32_t(i), need});
        }
        for (const Touch& tc : touched) listed[std::size_t(tc.slot)] = 0;
        if (step > 0) clock.lap(kJoinStates);
        // A joining point's φ is interiorPhi(φ(0), step); it has settled (is not stored) iff
        // its squared distance from the centre is ≥ this (exact, see settledSquaredDistance).
        const double settledFrom = detail::settledSquaredDistance(interiorPhi, gamma, sphere.radiusVoxels, h, step);
        detail::meetingFor(touched.size(), 8, [&](const tbb::blocked_range<std::size_t>& range) {
          std::int64_t boneChange = 0;
          for (std::size_t j = range.begin(); j != range.end(); ++j) {
            const Touch& tc = touched[j];
            LeafState& st = leaves[std::size_t(tc.slot)];
            if (tc.need & kNew) {  // the static inputs
                st.chi = leafBits(chiTree, st.origin);
                st.caps = leafBits(in.capStart->tree(), st.origin);
                const Bits e = leafBits(in.capEnd->tree(), st.origin);
                for (int x = 0; x < 8; ++x) st.caps.w[x] |= e.w[x];
                if (in.watch) st.watch = leafBits(in.watch->tree(), st.origin);
            }
            if (tc.need & kGrow) {
                st.phi = arrays->phi.take();
                index.setFront(st.origin, &st);
                st.tau = arrays->tau.take();
                std::fill_n(st.tau, 512, std::int16_t(0));
                st.tauZero = true;
            }
            // τ of a joining point is 0 already: τ is 0 off the front (arrays start at 0, and a
            // point leaves the front only by a flip, which only a moving point makes, and a
            // moving point's τ is set to 0).
            const Bits& z = fronts[tc.at];
            float* phiValues = st.phi;
            // |p − c|² from the squares per axis: squaredDistance()'s bits (see LeafAxisSquares).
            const detail::LeafAxisSquares sq(sphere.centre, st.origin);
            for (int x = 0; x < 8; ++x) {
                const std::uint64_t joining = z.w[x] & ~st.front.w[x];
                std::uint64_t settled = 0;
                for (std::uint64_t fresh = joining; fresh; fresh &= fresh - 1) {
                    const int bit = __builtin_ctzll(fresh);
                    const double d2 = sq.at(x, bit >> 3, bit & 7);
                    if (d2 >= settledFrom) {
                        settled |= std::uint64_t(1) << bit;
                    } else {
                        const float phi0 = detail::initialPhiOfSquaredDistance(d2, sphere.radiusVoxels, h);
                        phiValues[(x << 6) | bit] = interiorPhi(phi0, step);
                    }
                }
                st.front.w[x] |= joining;
                st.settled.w[x] |= settled;
            }
            boneChange += markBone(st);
            if (st.front.any()) continue;
            // The front left this leaf: it drops its arrays and caches.
            emptied[std::size_t(tc.slot)] = 1;
            arrays->phi.give(std::exchange(st.phi, nullptr));
            index.setFront(st.origin, nullptr);
            arrays->tau.give(std::exchange(st.tau, nullptr));
            arrays->normals.give(std::exchange(st.normals, nullptr));
            st.normalKnown = Bits{};
            st.cache = SupportCache{};
            st.hat.known = Bits{};  // (its events of this step are still to be read)
            arrays->low.give(std::exchange(st.hat.low, nullptr));
          }
          boneTotal += boneChange;
        });
        if (step > 0) clock.lap(kJoinPoints);
        // The next front leaves: the current ones but the emptied, with the new (kGrow; none
        // of them was on the front), in Morton order (mortonKey).
        joined.clear();
        for (const Touch& tc : touched)
            if (tc.need & kGrow) joined.push_back(tc.slot);
        const auto before = [&](std::int32_t a, std::int32_t b) {
            return keyOf[std::size_t(a)] < keyOf[std::size_t(b)];
        };
        std::sort(joined.begin(), joined.end(), before);
        std::vector<std::int32_t> next;
        next.reserve(active.size() + joined.size());
        auto j = joined.begin();
        for (const std::int32_t s : active) {
            if (emptied[std::size_t(s)]) continue;
            for (; j != joined.end() && before(*j, s); ++j) next.push_back(*j);
            next.push_back(s);
        }
        next.insert(next.end(), j, joined.end());
        for (const Touch& tc : touched) emptied[std::size_t(tc.slot)] = 0;
        return next;
    };

    // The front leaves of state t, in Morton order.
    std::vector<std::int32_t> active;
    {
        std::vector<Coord> origins;
        for (auto it = inside->tree().cbeginLeaf(); it; ++it) origins.push_back(it->origin());
        std::sort(origins.begin(), origins.end());
        active = joinFront(origins, 0, {});
    }

    clock.lap(kSetup);
    int stall = 0;
    bool reached = false;  // a watched voxel has changed sign (quiet steps count from then)
    int step = 0;
    const int span = kLeaf + 2 * k;
    // The decision pass's buffers, one set per thread for the whole evolution (each task of
    // every step reuses them; everything in them is written before it is read).
    tbb::enumerable_thread_specific<DecisionScratch> scratches([span] { return DecisionScratch(span); });
    for (; step < rp.maxIterations; ++step) {
        if (scope.stopRequested()) scope.throwIfCancelled();
        if (params.snapshotEvery > 0 && step % params.snapshotEvery == 0)
            result.snapshots.push_back(snapshotOf(*in.chi, *inside, leaves, SettledPhi{sphere, h, interiorPhi, step}, h, step));
        const auto stateAt = [&](const Coord& origin) { return index.frontAt(origin); };
        const std::uint32_t stamp = std::uint32_t(step) + 1;
        // Marks the leaves within K of leaf `o` (with relaxed atomic stores: several leaves may
        // mark one, always with the same value).
        const auto markAround = [&](const Coord& o, const auto& field, std::uint32_t value) {
            for (int dx = -K; dx <= K; ++dx)
                for (int dy = -K; dy <= K; ++dy)
                    for (int dz = -K; dz <= K; ++dz) {
                        const std::int32_t t = index.slotAt(o + Coord(dx * kLeaf, dy * kLeaf, dz * kLeaf));
                        if (t >= 0) __atomic_store_n(&field(leaves[std::size_t(t)].hat), value, __ATOMIC_RELAXED);
                    }
        };
        // n of front points near bone, air and bone alike: the inside set's own normal over the
        // ball (detail::NormalBall).
        detail::meetingFor(active.size(), 4, [&](const tbb::blocked_range<std::size_t>& range) {
            for (std::size_t i = range.begin(); i != range.end(); ++i) {
                LeafState& s = leaves[std::size_t(active[i])];
                if (s.boneWithin2K == 0) continue;
                if (!s.normals) {
                    s.normals = arrays->normals.take();
                    std::fill_n(s.normals, 512, Vec3f(0.0f));
                    s.normalKnown = Bits{};
                }
                Bits todo;
                for (int x = 0; x < 8; ++x) todo.w[x] = s.front.w[x] & ~s.normalKnown.w[x];
                if (!todo.any()) continue;
                const Coord o = s.origin;
                InsideRows insideRows;
                {
                    int x0 = 8, x1 = -1;
                    std::uint64_t any = 0;
                    for (int x = 0; x < 8; ++x)
                        if (todo.w[x]) {
                            x0 = std::min(x0, x);
                            x1 = x;
                            any |= todo.w[x];
                        }
                    int y0 = 8, y1 = -1;
                    for (int y = 0; y < 8; ++y)
                        if ((any >> (8 * y)) & 0xffu) {
                            y0 = std::min(y0, y);
                            y1 = y;
                        }
                    insideRows.load([&](const Coord& q) { return index.insideAt(q); }, o, x0 - m, x1 + m, y0 - m, y1 + m);
                }
                s.hat.normals.clear();
                s.hat.normalStamp = stamp;
                for (int x = 0; x < 8; ++x) {
                    s.normalKnown.w[x] |= todo.w[x];
                    std::uint64_t changed = 0;
                    std::uint64_t bits = todo.w[x];
                    while (bits) {
                        const int bit = __builtin_ctzll(bits);
                        const bool isBone = (s.bone.w[x] >> bit) & 1u;
                        bits &= bits - 1;
                        const int y = bit >> 3, z = bit & 7;
                        const Coord c = o + Coord(x, y, z);
                        int g[3];
                        insideRows.gradient(ballRows, x, y, z, g);
                        const Vec3f n = detail::normalFromGradient(g[0], g[1], g[2]);
                        // A bone normal that changes is an event for the bounds around (for a
                        // point that joins, the entry is an old one or zero: an event too many,
                        // which only lowers bounds), and voids the point's own bound.
                        Vec3f& entry = s.normals[std::size_t((x << 6) | bit)];
                        if (isBone && std::memcmp(&entry, &n, sizeof n) != 0) {
                            s.hat.normals.push_back({c, entry, n, false});
                            changed |= std::uint64_t(1) << bit;
                        }
                        entry = n;
                    }
                    s.hat.known.w[x] &= ~changed;
                }
                if (!s.hat.normals.empty())
                    markAround(o, [](HatBound& h) -> std::uint32_t& { return h.normalsNear; }, stamp);
                Bits air;
                for (int x = 0; x < 8; ++x) air.w[x] = s.front.w[x] & ~s.bone.w[x];
                s.cones[0] = coneOf(s.normals, air);
                s.cones[1] = coneOf(s.normals, s.bone);
            }
        });

        clock.lap(kNormals);
        // ---- φ += F (fused into the decision pass: a leaf's φ is read by nothing else in a
        // step); points reaching φ ≥ 0 are marked `flipped` and leave the inside afterwards.
        // Counts are summed per chunk of leaves, then once per chunk into the totals.
        struct Tally {
            std::uint32_t flips = 0, watched = 0, front = 0, frontWatched = 0, waiting = 0, counted = 0;
        };
        std::atomic<std::uint32_t> flips{0}, flipsWatched{0}, waiting{0}, counted{0}, frontTotal{0}, frontWatched{0};
        const auto advance = [&](LeafState& s, Tally& t) {
            float* values = s.phi;
            int x0 = -1, x1 = -1;
            std::uint64_t any = 0;
            for (int x = 0; x < 8; ++x) {
                s.flipped.w[x] = s.move.w[x] & s.settled.w[x];  // φ from [−γ, 0) to ≥ 0
                std::uint64_t bits = s.move.w[x] & ~s.settled.w[x];
                while (bits) {
                    const int bit = __builtin_ctzll(bits);
                    bits &= bits - 1;
                    float& v = values[(x << 6) | bit];
                    v = v + gamma;
                    if (v >= 0.0f) s.flipped.w[x] |= std::uint64_t(1) << bit;
                }
                t.flips += std::uint32_t(__builtin_popcountll(s.flipped.w[x]));
                if (s.flipped.w[x]) {
                    if (x0 < 0) x0 = x;
                    x1 = x;
                    any |= s.flipped.w[x];
                }
                t.watched += std::uint32_t(__builtin_popcountll(in.watch ? s.flipped.w[x] & s.watch.w[x] : s.flipped.w[x]));
                t.front += std::uint32_t(__builtin_popcountll(s.front.w[x]));
                t.frontWatched += std::uint32_t(__builtin_popcountll(in.watch ? s.front.w[x] & s.watch.w[x] : s.front.w[x]));
            }
            if (any) {
                int y0 = 8, y1 = -1;
                std::uint64_t zs = 0;
                for (int y = 0; y < 8; ++y) {
                    const std::uint64_t row = (any >> (8 * y)) & 0xffu;
                    if (!row) continue;
                    zs |= row;
                    y0 = std::min(y0, y);
                    y1 = y;
                }
                // The local box of `flipped`, kept in the leaf index (read by the invalidation).
                index.setFlipBox(s.origin, stamp, Coord(x0, y0, __builtin_ctzll(zs)), Coord(x1, y1, 63 - __builtin_clzll(zs)));
            }
            // Bone points that gave way: events for the bounds at the next step (n(q) is known:
            // a bone front point lies within K leaves of itself).
            const std::uint32_t next = stamp + 1;
            std::vector<HatEvent>& gone = s.hat.flips[next & 1u];
            gone.clear();
            s.hat.flipStamp[next & 1u] = next;
            for (int x = 0; x < 8; ++x)
                for (std::uint64_t b = s.flipped.w[x] & s.bone.w[x]; b; b &= b - 1) {
                    const int bit = __builtin_ctzll(b);
                    const Vec3f n = s.normals[std::size_t((x << 6) | bit)];
                    gone.push_back({s.origin + Coord(x, bit >> 3, bit & 7), n, n, true});
                }
            if (!gone.empty())
                markAround(s.origin, [&](HatBound& h) -> std::uint32_t& { return h.flipsNear[next & 1u]; }, next);
            t.waiting += s.waiting;
            t.counted += s.counted;
        };
        // ---- decisions (state t only): F ∈ {0, γ} and τ(t+1), written per point
        detail::meetingFor(active.size(), 4, [&](const tbb::blocked_range<std::size_t>& range) {
          DecisionScratch& scratch = scratches.local();
          std::vector<std::uint64_t>& rowF = scratch.rowF;
          std::vector<std::uint64_t>& rowB = scratch.rowB;
          std::vector<const Vec3f*>& rowNormals = scratch.rowNormals;
          std::vector<std::uint32_t>&col = scratch.col, &slide = scratch.slide, &sumF = scratch.sumF, &sumB = scratch.sumB;
          std::uint64_t *filledF = scratch.filledF.data(), *filledB = scratch.filledB.data(), *filledA = scratch.filledA.data();
          const auto decideLeaf = [&](LeafState& s) {
            const Coord o = s.origin;
            const bool nearBone = s.boneWithinK > 0;
            s.waiting = s.counted = 0;
            const Bits& caps = s.caps;
            if (!nearBone) {
                // No bone front point within reach: λ = 1 for every point (air, free space), so
                // all move except in the caps, and τ := 0 everywhere — word by word (which keeps τ = 0
                // off the front, as joining points rely on).
                for (int x = 0; x < 8; ++x) s.move.w[x] = s.front.w[x] & ~caps.w[x];
                if (!s.tauZero) std::fill_n(s.tau, 512, std::int16_t(0));
                s.tauZero = true;
                s.cache.known = Bits{};  // unused here; so invalidation can skip this leaf
                s.hat.known = Bits{};
                return;
            }
            for (auto& w : s.move.w) w = 0;
            if (s.hat.known.any() && (s.hat.normalsNear == stamp || s.hat.flipsNear[stamp & 1u] == stamp)) {  // lower the bounds by this step's events around
                const ConeVerdict boneCone(s.cones[1], acosAlpha);
                const auto apply = [&](const std::vector<HatEvent>& events) {
                    for (const HatEvent& e : events) {
                        CoordBBox part(e.q - Coord(k), e.q + Coord(k));
                        part.intersect(CoordBBox(o, o + Coord(kLeaf - 1)));
                        if (part.empty()) continue;
                        // The cone of this leaf's bone normals (all n(p) here) may settle it
                        // for every p at once: `before` aligned with none, or `after` with all.
                        if (boneCone(e.before) < 0) continue;
                        if (!e.gone && boneCone(e.after) > 0) continue;
                        const Coord a0 = part.min() - o, a1 = part.max() - o;
                        const std::uint64_t zrun = detail::zRunBits(a0.z(), a1.z());
                        std::uint64_t m = 0;
                        for (int y = a0.y(); y <= a1.y(); ++y) m |= zrun << (8 * y);
                        for (int x = a0.x(); x <= a1.x(); ++x)
                            for (std::uint64_t b = s.hat.known.w[x] & s.front.w[x] & m; b; b &= b - 1) {
                                const int bit = __builtin_ctzll(b);
                                if (o + Coord(x, bit >> 3, bit & 7) == e.q) continue;
                                const std::size_t pi = std::size_t((x << 6) | bit);
                                const Vec3f& np = s.normals[pi];
                                std::uint16_t& low = s.hat.low[pi];
                                if (low > 0 && detail::aligned(e.before, np, alpha) &&
                                    (e.gone || !detail::aligned(e.after, np, alpha)))
                                    --low;
                            }
                    }
                };
                for (int dx = -K; dx <= K; ++dx)
                    for (int dy = -K; dy <= K; ++dy)
                        for (int dz = -K; dz <= K; ++dz) {
                            const std::int32_t t = index.slotAt(o + Coord(dx * kLeaf, dy * kLeaf, dz * kLeaf));
                            if (t < 0) continue;
                            const HatBound& h = leaves[std::size_t(t)].hat;
                            if (h.flipStamp[stamp & 1u] == stamp) apply(h.flips[stamp & 1u]);
                            if (h.normalStamp == stamp) apply(h.normals);
                        }
            }
            const LeafState* around[kMaxBoxLeaves][kMaxBoxLeaves][kMaxBoxLeaves] = {};
            // Box row (x, y) (x, y in [0, span), local x − k, y − k) crosses up to 2K + 1 leaves
            // along z: fn(state, wx, wy, lz) for each that is on the front, where (wx, wy) is the
            // row in that leaf and its z = j is bit j + 8·lz + k of the box row.
            const auto forRowSegments = [&](int x, int y, const auto& fn) {
                const int gx = x - k, gy = y - k;  // relative to o
                const int lx = (gx + 8 * K) / 8 - K, ly = (gy + 8 * K) / 8 - K;
                const int wx = gx - lx * 8, wy = gy - ly * 8;
                for (int lz = -K; lz <= K; ++lz)
                    if (const LeafState* t = around[lx + K][ly + K][lz + K]) fn(*t, wx, wy, lz);
            };
            // The points to count: front points off the caps whose λ ≥ s is not cached (a point
            // in the caps is decided without a count, so it never has a cached λ).
            int todo = 0, x0 = 8, x1 = -1;
            std::uint64_t todoRows = 0;  // bit 8y + z: some x has a point to count at (y, z)
            for (int x = 0; x < 8; ++x) {
                const std::uint64_t t = s.front.w[x] & ~s.cache.known.w[x] & ~caps.w[x];
                if (!t) continue;
                todo += __builtin_popcountll(t);
                x0 = std::min(x0, x);
                x1 = x;
                todoRows |= t;
            }
            // With many points, |W| for the whole leaf by window sums (all rows); else only the
            // rows of the boxes of the points to count: x in [rx0, rx1], y in [ry0, ry1].
            const bool leafSums = todo >= 24;  // about where the leaf's sums cost less than counting each box
            int rx0 = 0, rx1 = span - 1, ry0 = 0, ry1 = span - 1;
            if (todo > 0) {
                for (int dx = -K; dx <= K; ++dx)
                    for (int dy = -K; dy <= K; ++dy)
                        for (int dz = -K; dz <= K; ++dz)
                            around[dx + K][dy + K][dz + K] = stateAt(o + Coord(dx * kLeaf, dy * kLeaf, dz * kLeaf));
                if (!leafSums) {
                    int y0 = 8, y1 = -1;
                    for (int y = 0; y < 8; ++y)
                        if ((todoRows >> (8 * y)) & 0xffu) {
                            y0 = std::min(y0, y);
                            y1 = y;
                        }
                    rx0 = x0;
                    rx1 = x1 + 2 * k;
                    ry0 = y0;
                    ry1 = y1 + 2 * k;
                }
                const std::uint64_t keep = span >= 64 ? ~std::uint64_t(0) : ((std::uint64_t(1) << span) - 1);
                for (int x = rx0; x <= rx1; ++x) {
                    filledF[x] = filledB[x] = filledA[x] = 0;
                    for (int y = ry0; y <= ry1; ++y) {
                        std::uint64_t f = 0, b = 0;
                        const Vec3f** segments = rowNormals.data() + std::size_t(x * span + y) * kMaxBoxLeaves;
                        forRowSegments(x, y, [&](const LeafState& t, int wx, int wy, int lz) {
                            const std::uint64_t fb = (t.front.w[wx] >> (wy * 8)) & 0xffu;
                            const std::uint64_t bb = (t.bone.w[wx] >> (wy * 8)) & 0xffu;
                            segments[lz + K] = t.normals + ((wx << 6) | (wy << 3));
                            const int shift = lz * 8 + k;
                            if (shift >= 0) {
                                f |= fb << shift;
                                b |= bb << shift;
                            } else {
                                f |= fb >> -shift;
                                b |= bb >> -shift;
                            }
                        });
                        f &= keep;
                        b &= keep;
                        rowF[std::size_t(x * span + y)] = f;
                        rowB[std::size_t(x * span + y)] = b;
                        filledF[x] |= std::uint64_t(f != 0) << y;
                        filledB[x] |= std::uint64_t(b != 0) << y;
                        filledA[x] |= std::uint64_t((f & ~b) != 0) << y;
                    }
                }
                if (leafSums) {
                    leafBoxCounts(rowF.data(), k, col.data(), slide.data(), sumF.data());
                    leafBoxCounts(rowB.data(), k, col.data(), slide.data(), sumB.data());
                }
            }
            const std::uint64_t zwindow = (std::uint64_t(1) << (2 * k + 1)) - 1, ywindow = zwindow;
            // Cones of the box region's air and bone normals, merged from the leaves' cones
            // when a support count first needs one.
            ConeVerdict regionCone[2];
            bool conesMerged = false;
            const auto mergeRegionCones = [&] {
                const NormalCone* parts[2][kMaxBoxLeaves * kMaxBoxLeaves * kMaxBoxLeaves];
                int n = 0;
                for (int dx = -K; dx <= K; ++dx)
                    for (int dy = -K; dy <= K; ++dy)
                        for (int dz = -K; dz <= K; ++dz)
                            if (const LeafState* t = around[dx + K][dy + K][dz + K]) {
                                parts[0][n] = &t->cones[0];
                                parts[1][n] = &t->cones[1];
                                ++n;
                            }
                regionCone[0] = ConeVerdict(mergeCones(parts[0], n), acosAlpha);
                regionCone[1] = ConeVerdict(mergeCones(parts[1], n), acosAlpha);
                conesMerged = true;
            };
            // λ(p) ≥ s: counts in the W box (rows), then Ŵ until the answer is certain.
            const auto supportOf = [&](LeafState& st, int x, int bit, bool isBone) {
                const int y = bit >> 3, z = bit & 7;
                const std::uint64_t zmask = zwindow << z;
                std::uint32_t total = 0, bone = 0;
                if (leafSums) {
                    total = sumF[std::size_t((x << 6) | bit)];
                    bone = sumB[std::size_t((x << 6) | bit)];
                } else {
                    for (int bx = x; bx <= x + 2 * k; ++bx)
                        for (std::uint64_t ys = filledF[bx] & (ywindow << y); ys; ys &= ys - 1) {
                            const std::size_t r = std::size_t(bx * span + __builtin_ctzll(ys));
                            total += std::uint32_t(__builtin_popcountll(rowF[r] & zmask));
                            bone += std::uint32_t(__builtin_popcountll(rowB[r] & zmask));
                        }
                }
                total -= 1;  // W excludes p
                if (isBone) bone -= 1;
                // An air point with no bone in its box is in free space: λ = 1.
                if (!isBone && bone == 0) return true;
                // Ŵ: front points of p's kind whose normal agrees with n(p). λ ≥ s ⇔ |Ŵ| ≥ need,
                // need = ⌈s·|W|⌉ (|Ŵ| is an integer).
                if (total == 0) return true;
                const auto need = std::uint32_t(std::ceil(rp.supportThreshold * double(total)));
                std::uint32_t candidates = isBone ? bone : total - bone;
                std::uint32_t same = 0;
                const std::size_t pi = std::size_t((x << 6) | bit);
                const std::uint64_t one = std::uint64_t(1) << bit;
                if (isBone && (st.hat.known.w[x] & one) && st.hat.low[pi] >= need) return true;
                if (candidates < need) return false;  // need ≥ 1 here (s > 0, |W| > 0)
                const auto keep = [&](std::uint32_t low) {
                    if (!isBone) return;
                    if (!st.hat.low) st.hat.low = arrays->low.take();
                    st.hat.low[pi] = std::uint16_t(std::min<std::uint32_t>(low, 0xffffu));
                    st.hat.known.w[x] |= one;
                };
                const Vec3f np = st.normals[std::size_t((x << 6) | bit)];
                if (!conesMerged) mergeRegionCones();
                const int all = regionCone[isBone ? 1 : 0](np);
                if (all > 0) {
                    keep(candidates);
                    return candidates >= need;
                }
                if (all < 0) return false;  // need ≥ 1
                const std::size_t selfRow = std::size_t((x + k) * span + y + k);
                const std::uint64_t* filled = isBone ? filledB : filledA;
                for (int bx = x; bx <= x + 2 * k; ++bx)
                    for (std::uint64_t ys = filled[bx] & (ywindow << y); ys; ys &= ys - 1) {
                        const std::size_t r = std::size_t(bx * span + __builtin_ctzll(ys));
                        std::uint64_t q = (isBone ? rowB[r] : rowF[r] & ~rowB[r]) & zmask;
                        if (r == selfRow) q &= ~(std::uint64_t(1) << (z + k));  // W excludes p
                        if (!q) continue;
                        const Vec3f* const* segments = rowNormals.data() + r * kMaxBoxLeaves;
                        // The row's candidates without a branch on each test (its outcome is
                        // data-dependent), then the early exits once per row: `same` only
                        // grows by points actually aligned, so a kept bound is still a lower
                        // bound, and the answer is the same as with a test per candidate.
                        candidates -= std::uint32_t(__builtin_popcountll(q));
                        while (q) {
                            // Bit qz is z = qz − k: leaf lz = ⌊(qz − k)/8⌋ of the row, entry (qz − k) mod 8.
                            const int zz = __builtin_ctzll(q) - k + 8 * K;
                            q &= q - 1;
                            same += std::uint32_t(detail::aligned(segments[zz >> 3][zz & 7], np, alpha));
                        }
                        // A bone point counts on to 2·need, so its bound lasts.
                        if (same >= need && (!isBone || same >= 2 * need)) {
                            keep(same);
                            return true;
                        }
                        if (same + candidates < need) {
                            keep(same);
                            return false;
                        }
                    }
                keep(same);
                return same >= need;
            };
            std::int16_t* tauValues = s.tau;
            for (int x = 0; x < 8; ++x) {
                std::uint64_t bits = s.front.w[x];
                while (bits) {
                    const int bit = __builtin_ctzll(bits);
                    bits &= bits - 1;
                    const std::uint64_t one = std::uint64_t(1) << bit;
                    const bool isBone = s.bone.w[x] & one;
                    std::int16_t& t = tauValues[(x << 6) | bit];
                    if (caps.w[x] & one) {  // Z ∩ (C_s ∪ C_e): F = 0, τ := 0
                        t = 0;
                        continue;
                    }
                    bool supported = true;  // no bone in the box: W is all air, λ = 1
                    if (nearBone) {
                        if (s.cache.known.w[x] & one) {
                            supported = s.cache.supported.w[x] & one;
                        } else {
                            ++s.counted;
                            supported = supportOf(s, x, bit, isBone);
                            s.cache.known.w[x] |= one;
                            if (supported)
                                s.cache.supported.w[x] |= one;
                            else
                                s.cache.supported.w[x] &= ~one;
                        }
                    }
                    bool moves;
                    if (supported) {  // λ ≥ 1/4: air moves on, bone holds
                        moves = !isBone;
                        t = 0;
                    } else if (t < rp.tauMax) {  // wait
                        moves = false;
                        t = std::int16_t(t + 1);
                        ++s.waiting;
                    } else {  // waited τ_max: bone gives way, air holds (a bridge)
                        moves = isBone;
                        t = 0;
                    }
                    if (moves) s.move.w[x] |= one;
                }
            }
            s.tauZero = s.waiting == 0;
          };
          Tally tally;
          for (std::size_t i = range.begin(); i != range.end(); ++i) {
            if (progress.stopRequested()) return;
            LeafState& s = leaves[std::size_t(active[i])];
            decideLeaf(s);
            advance(s, tally);
          }
          flips += tally.flips;
          flipsWatched += tally.watched;
          waiting += tally.waiting;
          counted += tally.counted;
          frontTotal += tally.front;
          frontWatched += tally.frontWatched;
        });
        scope.throwIfCancelled();
        clock.lap(kDecide);

        FrontStep stats;
        stats.boneFront = std::uint32_t(boneTotal.load());
        stats.flipped = flips;
        stats.flippedWatched = flipsWatched;
        stats.waiting = waiting;
        stats.supportComputed = counted;
        stats.front = frontTotal;
        stats.frontWatched = frontWatched;
        result.history.push_back(stats);

        // ---- topology: flipped points leave inside and the front; their inside neighbours join
        // The inside changes where points flipped: forget λ within k + m voxels of them, and
        // the normals within m (the normal ball's reach). λ(p) reads the front, χ and the normals
        // of the points q of its box (|q − p|∞ ≤ k); q's front membership reads the inside within
        // 1 ≤ m of q, q's normal within m, p's own normal within m of p. So a flip at f can
        // change λ(p) only if |f − p|∞ ≤ k + m, and n(p) only if |f − p|∞ ≤ m. What is forgotten is the box of a leaf's flips grown by
        // that much: a superset of those p. Each leaf that holds cached values clears its own
        // bits from the flip boxes of the leaves around it (only active leaves flip, and a leaf
        // that leaves the front drops its caches), so no two tasks write the same word.
        // In the same pass each leaf applies its own flips (its inside mask word by word: a mask
        // leaf's value is its active state; and its front bits). Nothing in this pass reads
        // another leaf's masks.
        // The front changes only in a leaf that flipped and in its face neighbours whose side its
        // flip box touches. A leaf that flipped reports, in this pass (in parallel), itself (bit 0
        // of `sides`) and the face neighbours that did not flip whose side its flip box touches
        // (bit d: the one at kSide[d]), unless a flipping face neighbour of theirs with a smaller
        // Morton key touches them too (that one reports them). So each changed leaf is reported
        // once, by a rule every leaf applies alone; the list is gathered after the pass.
        sides.assign(active.size(), 0);
        sideOrigins.resize(active.size());
        const auto opposite = [](int d) { return d % 2 == 1 ? d + 1 : d - 1; };
        // Whether flip box f touches its leaf's side d (1…6: −x, +x, −y, +y, −z, +z).
        const auto touches = [](const LeafIndex::FlipBox& f, int d) {
            const int a = (d - 1) / 2;
            return d % 2 == 1 ? f.lo[a] == 0 : f.hi[a] == kLeaf - 1;
        };
        const auto invalidate = [&](std::size_t i) {
            LeafState& st = leaves[std::size_t(active[i])];
            const Coord o = st.origin;
            std::uint8_t report = 0;
            if (st.flipped.any()) {
                report = 1;
                const LeafIndex::FlipBox& f = *index.flipBoxAt(o, stamp);
                for (int d = 1; d <= 6; ++d) {
                    if (!touches(f, d)) continue;
                    const Coord x = o + kSide[d];
                    if (index.cell(x) < 0 || index.flipBoxAt(x, stamp)) continue;  // a leaf that flipped reports itself
                    bool mine = true;
                    for (int e = 1; e <= 6 && mine; ++e) {
                        const Coord y = x + kSide[e];
                        if (e == opposite(d)) continue;  // (that is this leaf)
                        const LeafIndex::FlipBox* g = index.flipBoxAt(y, stamp);
                        mine = !(g && touches(*g, opposite(e)) && mortonKey(y) < st.spaceKey);
                    }
                    if (mine) report |= std::uint8_t(1u << d);
                }
            }
            sides[i] = report;
            if (report) sideOrigins[i] = o;
            if (st.flipped.any()) {
                ENGINE_ASSERT(st.inside, "level set: a front leaf without inside leaf");
                for (int x = 0; x < 8; ++x) {
                    const std::uint64_t keep = ~st.flipped.w[x];
                    const openvdb::Index w = openvdb::Index(x);
                    st.inside->getValueMask().template getWord<std::uint64_t>(w) &= keep;
                    st.front.w[x] &= keep;
                    st.settled.w[x] &= keep;
                    st.hat.known.w[x] &= keep;  // a point that left has no bound to keep
                }
            }
            const bool support = st.cache.known.any(), normals = st.normalKnown.any();
            if (!support && !normals) return;
            const auto forget = [&](Bits& known, const Coord& lo, const Coord& hi) {
                CoordBBox part(lo, hi);
                part.intersect(CoordBBox(o, o + Coord(kLeaf - 1)));
                if (part.empty()) return;
                const Coord a0 = part.min() - o, a1 = part.max() - o;
                const std::uint64_t zrun = detail::zRunBits(a0.z(), a1.z());
                std::uint64_t m = 0;
                for (int y = a0.y(); y <= a1.y(); ++y) m |= zrun << (8 * y);
                for (int x = a0.x(); x <= a1.x(); ++x) known.w[x] &= ~m;
            };
            const int reach = support ? R : (m + kLeaf - 1) / kLeaf;
            for (int dx = -reach; dx <= reach; ++dx)
                for (int dy = -reach; dy <= reach; ++dy)
                    for (int dz = -reach; dz <= reach; ++dz) {
                        const Coord no = o + Coord(dx * kLeaf, dy * kLeaf, dz * kLeaf);
                        const LeafIndex::FlipBox* f = index.flipBoxAt(no, stamp);
                        if (!f) continue;  // no flips there this step
                        const Coord lo = no + Coord(f->lo[0], f->lo[1], f->lo[2]), hi = no + Coord(f->hi[0], f->hi[1], f->hi[2]);
                        if (support) forget(st.cache.known, lo - Coord(k + m), hi + Coord(k + m));
                        if (normals) forget(st.normalKnown, lo - Coord(m), hi + Coord(m));
                    }
        };
        detail::meetingFor(active.size(), 16, [&](const tbb::blocked_range<std::size_t>& range) {
            for (std::size_t i = range.begin(); i != range.end(); ++i) invalidate(i);
        });
        clock.lap(kInvalidate);
        // The changed leaves, each once, in the order of the leaves that report them (the front's
        // Morton order; a neighbour right after the leaf that reports it).
        std::vector<Coord> affected;
        for (std::size_t i = 0; i < active.size(); ++i) {
            if (!sides[i]) continue;
            for (int d = 0; d <= 6; ++d)
                if (sides[i] >> d & 1) affected.push_back(sideOrigins[i] + kSide[d]);
        }
        clock.lap(kTopology);
        active = joinFront(affected, step + 1, active);
        clock.lap(kJoin);
        scope.setFraction(std::min(1.0, double(step + 1) / double(rp.maxIterations)));
        // Quiet steps count from the first sign change in the watched voxels, not from the first
        // front point there: where M reaches the corners of its box, the sphere touches M at
        // step 0 and those bone points hold while the rest of the front is still far away.
        reached = reached || stats.flippedWatched > 0;
        // A quiet step: nothing watched flipped, once the front is there (or nothing flipped at
        // all: a front that stopped before it got there has stopped too).
        if (stats.flippedWatched == 0 && (reached || stats.flipped == 0)) {
            if (++stall >= rp.tauMax + 1) {
                result.converged = true;
                ++step;
                break;
            }
        } else {
            stall = 0;
        }
    }
    result.iterations = step;

    // ---- outputs
    openvdb::tools::pruneInactive(inside->tree());
    const detail::FrontOutput out = detail::buildFrontOutput(*in.chi, *inside, frontValues(leaves, SettledPhi{sphere, h, interiorPhi, step}), float(h),
                                                             result.iterations, "phi", "tau");
    result.phi = out.phi;
    result.front = out.front;
    result.tau = out.tau;
    result.inside = inside;
    // φ(0) as a grid is an output only: made last, once the states and the level set's φ, τ
    // and normal arrays (the pools' chunks) are freed, so that its leaves can reuse that heap
    // memory instead of faulting in fresh pages (made first, it took ~65 ms of the 512³
    // phantom's setup; now ~25 ms at the end).
    leaves.release();
    arrays.reset();
    if (params.keepInitialPhi) result.phiInitial = detail::initialPhiGrid(*in.chi, sphere, h, volume);
    clock.lap(kOutput);
    result.phaseSeconds = clock.result();
    return result;
}

}  // namespace engine
