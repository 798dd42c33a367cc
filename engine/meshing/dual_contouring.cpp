// SPDX-License-Identifier: Apache-2.0
// Dual contouring with an exact grid–triangle relation.
//
// Work is split into 8³ blocks aligned with OpenVDB's leaf nodes. χ is handled as the leaves'
// 512-bit masks: shifted copies of a block's mask give, in a few word operations, every voxel's
// neighbour in a direction (the crossed edges) or every cell's corners (the cells that carry a
// surface). Only those few voxels and cells are then visited one by one. Every index (edge,
// vertex, triangle) comes from per-block counts and prefix sums in a fixed block order, so the
// mesh is identical for any number of threads.
#include "engine/meshing/dual_contouring.h"

#include "engine/core/errors.h"
#include "engine/core/detail/leaf_bits.h"
#include "engine/core/volume_info.h"
#include "engine/meshing/mesh_quality.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <bitset>
#include <cmath>
#include <numeric>

namespace engine {

std::vector<std::uint32_t> GridTriangleRelation::trianglesOf(const Coord& p) const {
    std::vector<std::uint32_t> out;
    if (!firstTriangle) return out;
    int first = 0;
    if (!firstTriangle->tree().probeValue(p, first)) return out;
    for (std::size_t t = std::size_t(first); t < numTriangles() && insideVoxel(t) == p; ++t)
        out.push_back(std::uint32_t(t));
    return out;
}

using detail::BitNeighbourhood;
using detail::Bits;
using detail::kHighZ;
using detail::kLowZ;
using detail::leafBits;

namespace {

constexpr int kBlock = 8;  // = leaf dimension

/// Corner c of a cell has local coordinates (c&1, c>>1&1, c>>2&1).
int cornerBit(int c, int axis) { return (c >> axis) & 1; }
int cornerIndex(int x, int y, int z) { return x | (y << 1) | (z << 2); }

/// Cube edge e: along axis a = e/4; its coordinates on the next two axes (cyclic) are
/// ob = e&1 and oc = e>>1&1.
struct CubeEdge {
    int axis, ob, oc;
    int corner0() const {
        int c[3] = {0, 0, 0};
        c[(axis + 1) % 3] = ob;
        c[(axis + 2) % 3] = oc;
        return cornerIndex(c[0], c[1], c[2]);
    }
    int corner1() const { return corner0() | (1 << axis); }
    int coordOn(int axisF) const {
        if (axisF == (axis + 1) % 3) return ob;
        if (axisF == (axis + 2) % 3) return oc;
        return -1;
    }
};
CubeEdge cubeEdge(int e) { return {e / 4, e & 1, (e >> 1) & 1}; }
int cubeEdgeId(int axis, int ob, int oc) { return axis * 4 + ob + 2 * oc; }

/// For each of the 256 corner configurations: which surface cycle each crossed edge belongs
/// to. On a face with four crossed edges the bone corners stay apart (χ is 6-connected), the
/// same rule on both sides of the face, so neighbouring cells agree and the mesh is manifold.
struct CellTable {
    std::int8_t cycleOfEdge[256][12];
    std::uint8_t numCycles[256];
    /// The crossed edges of each configuration: cycle, bone corner, air corner.
    struct Crossed {
        std::uint8_t cycle, bone, air;
    };
    Crossed crossed[256][12];
    std::uint8_t numCrossed[256];
    CellTable() {
        for (int config = 0; config < 256; ++config) {
            const auto bone = [&](int c) { return (config >> c) & 1; };
            int parent[12];
            std::iota(parent, parent + 12, 0);
            const auto find = [&](int x) {
                while (parent[x] != x) x = parent[x] = parent[parent[x]];
                return x;
            };
            const auto unite = [&](int a, int b) { parent[find(a)] = find(b); };
            bool isCrossed[12];
            for (int e = 0; e < 12; ++e) {
                const CubeEdge ce = cubeEdge(e);
                isCrossed[e] = bone(ce.corner0()) != bone(ce.corner1());
            }
            for (int f = 0; f < 3; ++f) {
                for (int side = 0; side < 2; ++side) {
                    int faceEdges[4], n = 0;
                    for (int e = 0; e < 12; ++e) {
                        const CubeEdge ce = cubeEdge(e);
                        if (ce.axis != f && ce.coordOn(f) == side && isCrossed[e]) faceEdges[n++] = e;
                    }
                    if (n == 2) unite(faceEdges[0], faceEdges[1]);
                    if (n == 4) {
                        // Pair the two crossed edges at each bone corner of the face.
                        for (int i = 0; i < 4; ++i)
                            for (int j = i + 1; j < 4; ++j) {
                                const CubeEdge a = cubeEdge(faceEdges[i]), b = cubeEdge(faceEdges[j]);
                                const int ab[2] = {a.corner0(), a.corner1()};
                                const int bb[2] = {b.corner0(), b.corner1()};
                                for (int x : ab)
                                    for (int y : bb)
                                        if (x == y && bone(x)) unite(faceEdges[i], faceEdges[j]);
                            }
                    }
                }
            }
            int label[12];
            std::fill(label, label + 12, -1);
            int cycles = 0;
            for (int e = 0; e < 12; ++e) {
                cycleOfEdge[config][e] = -1;
                if (!isCrossed[e]) continue;
                const int root = find(e);
                if (label[root] < 0) label[root] = cycles++;
                cycleOfEdge[config][e] = std::int8_t(label[root]);
            }
            numCycles[config] = std::uint8_t(cycles);
            numCrossed[config] = 0;
            for (int e = 0; e < 12; ++e) {
                if (cycleOfEdge[config][e] < 0) continue;
                const CubeEdge ce = cubeEdge(e);
                const bool boneAt0 = bone(ce.corner0());
                crossed[config][numCrossed[config]++] = {
                    std::uint8_t(cycleOfEdge[config][e]), std::uint8_t(boneAt0 ? ce.corner0() : ce.corner1()),
                    std::uint8_t(boneAt0 ? ce.corner1() : ce.corner0())};
            }
        }
    }
};

const CellTable& cellTable() {
    static const CellTable table;  // immutable after construction
    return table;
}

/// For every cell of a block (min corner m), the bit at m + (dx, dy, dz), dx, dy, dz ∈ {0, 1},
/// from the 2×2×2 leaves at the block's origin + {0, 8}³.
void cornerBits(const Bits nb[2][2][2], int dx, int dy, int dz, Bits& out) {
    for (int x = 0; x < 8; ++x) {
        const int ix = (x + dx) >> 3, wx = (x + dx) & 7;
        std::uint64_t plane[2];
        for (int iz = 0; iz < 2; ++iz) {
            const std::uint64_t a = nb[ix][0][iz].w[wx];
            plane[iz] = dy ? (a >> 8) | ((nb[ix][1][iz].w[wx] & 0xFFu) << 56) : a;
        }
        out.w[x] = dz ? ((plane[0] >> 1) & ~kHighZ) | ((plane[1] & kLowZ) << 7) : plane[0];
    }
}

/// ρ on the 3×3×3 leaves around a block (tiles and background where there is no leaf).
struct ValueNeighbourhood {
    const float* data[3][3][3];
    float constant[3][3][3];
    void load(const CtTree& tree, const Coord& o, int lo, int hi) {
        for (int i = lo; i < hi; ++i)
            for (int j = lo; j < hi; ++j)
                for (int k = lo; k < hi; ++k) {
                    const Coord c = o + Coord((i - 1) * 8, (j - 1) * 8, (k - 1) * 8);
                    const auto* leaf = tree.probeConstLeaf(c);
                    data[i][j][k] = leaf ? leaf->buffer().data() : nullptr;
                    constant[i][j][k] = leaf ? 0.0f : tree.getValue(c);
                }
    }
    float at(int x, int y, int z) const {
        const int i = (x + 8) >> 3, j = (y + 8) >> 3, k = (z + 8) >> 3;
        const float* d = data[i][j][k];
        return d ? d[((x & 7) << 6) | ((y & 7) << 3) | (z & 7)] : constant[i][j][k];
    }
};

/// How close to a voxel a crossing may come, as a fraction of its edge.
constexpr double kCrossingMargin = 1.0 / 64.0;

/// Crossing of ρ0 on the edge from bone voxel p (value rp ≥ ρ0) to its neighbour q (rq < ρ0), as
/// a fraction of the way from p to q, kept strictly inside the edge: [1/64, 1 − 1/64]. Where
/// ρ(p) = ρ0 exactly (integer HU puts many voxels there) the interpolated crossing is p itself,
/// and the crossings of all of p's edges would be one point, up to six vertices at one
/// position, which every STL reader joins into non-manifold edges and zero-area triangles. Kept
/// inside, they are distinct (1/64 voxel is far above single precision at any LPS position),
/// and a cell's vertex, the mean of its crossings, lies strictly inside its cell.
double crossingFraction(float rp, float rq, float iso) {
    const double t = (rp == rq) ? 0.5 : double(iso - rp) / double(rq - rp);
    return std::min(1.0 - kCrossingMargin, std::max(kCrossingMargin, t));
}

/// Per cell block: its mixed cells (corners not all alike), and for each of them, in bit order,
/// the configuration, the cycles that get a vertex and the index of its first vertex (local).
struct CellBlock {
    Coord origin;
    std::uint64_t vertexBase = 0;
    Bits mixed;
    std::uint16_t rankBefore[8];  ///< mixed cells in words before x
    std::vector<std::uint8_t> config, included;
    std::vector<std::uint16_t> firstVertex;
    std::vector<Vec3d> vertices;  ///< index space

    std::size_t slot(int x, int bit) const {
        return rankBefore[x] + std::size_t(__builtin_popcountll(mixed.w[x] & ((std::uint64_t(1) << bit) - 1)));
    }
};

bool lexLess(const Coord& a, const Coord& b) {
    return a.x() != b.x() ? a.x() < b.x() : (a.y() != b.y() ? a.y() < b.y() : a.z() < b.z());
}

Coord faceStep(int d) {
    const auto& o = kFaceNeighbours[std::size_t(d)];
    return Coord(o[0], o[1], o[2]);
}

/// Crossed edges of a block's voxels, per direction: bone & restricted & neighbour not bone.
struct BlockEdges {
    Bits edges[6];
    Bits any;
    std::uint64_t count = 0;
};

void blockEdges(const BitNeighbourhood& chi, const Bits* restrict, BlockEdges& out) {
    Bits base = chi.nb[1][1][1];
    if (restrict)
        for (int x = 0; x < 8; ++x) base.w[x] &= restrict->w[x];
    for (auto& v : out.any.w) v = 0;
    out.count = 0;
    for (int d = 0; d < 6; ++d) {
        Bits n;
        chi.neighbour(d, n);
        for (int x = 0; x < 8; ++x) {
            out.edges[d].w[x] = base.w[x] & ~n.w[x];
            out.any.w[x] |= out.edges[d].w[x];
            out.count += std::uint64_t(__builtin_popcountll(out.edges[d].w[x]));
        }
    }
}

}  // namespace

SurfaceMesh dualContour(const CtGrid& ct, const ChiGrid& chi, const DualContouringParams& params,
                        const MaskGrid* restrictTo, Progress& progress) {
    if (!std::isfinite(params.isoValue)) throw InvalidInput("mesh: iso value must be finite");
    uniformVoxelSize(ct, "mesh");
    ProgressScope scope(progress, "mesh");
    const CellTable& table = cellTable();
    const float iso = params.isoValue;
    const MaskTree& chiTree = chi.tree();
    const CtTree& ctTree = ct.tree();

    // Owner blocks: χ leaves (χ tiles are interior and own no edges).
    std::vector<Coord> ownerBlocks;
    for (auto it = chiTree.cbeginLeaf(); it; ++it) ownerBlocks.push_back(it->origin());
    std::sort(ownerBlocks.begin(), ownerBlocks.end(), lexLess);
    const std::size_t numOwners = ownerBlocks.size();

    // 1. Crossed edges per owner block.
    std::vector<std::uint64_t> edgeOffset(numOwners + 1, 0);
    tbb::parallel_for(std::size_t(0), numOwners, [&](std::size_t b) {
        if (progress.stopRequested()) return;
        BitNeighbourhood nb;
        nb.load(chiTree, ownerBlocks[b]);
        Bits r;
        if (restrictTo) r = leafBits(restrictTo->tree(), ownerBlocks[b]);
        BlockEdges be;
        blockEdges(nb, restrictTo ? &r : nullptr, be);
        edgeOffset[b + 1] = be.count;
    });
    scope.throwIfCancelled();
    std::vector<std::uint8_t> blockHasEdges(numOwners);
    for (std::size_t b = 0; b < numOwners; ++b) blockHasEdges[b] = edgeOffset[b + 1] > 0;
    std::partial_sum(edgeOffset.begin(), edgeOffset.end(), edgeOffset.begin());
    const std::uint64_t numEdges = edgeOffset.back();

    // 2. Cell blocks: cells around an owner voxel p have min corners in p − {0,1}³, so an owner
    //    block at o needs the cell blocks o + {−8, 0}³.
    std::vector<Coord> cellOrigins;
    for (std::size_t b = 0; b < numOwners; ++b) {
        if (!blockHasEdges[b]) continue;
        for (int c = 0; c < 8; ++c)
            cellOrigins.push_back(ownerBlocks[b] - Coord(cornerBit(c, 0) * kBlock, cornerBit(c, 1) * kBlock,
                                                        cornerBit(c, 2) * kBlock));
    }
    std::sort(cellOrigins.begin(), cellOrigins.end(), lexLess);
    cellOrigins.erase(std::unique(cellOrigins.begin(), cellOrigins.end()), cellOrigins.end());
    std::vector<CellBlock> cells(cellOrigins.size());
    tbb::parallel_for(std::size_t(0), cells.size(), [&](std::size_t b) {
        if (progress.stopRequested()) return;
        CellBlock& cb = cells[b];
        cb.origin = cellOrigins[b];
        Bits chiNb[2][2][2], restrictNb[2][2][2];
        for (int i = 0; i < 2; ++i)
            for (int j = 0; j < 2; ++j)
                for (int k = 0; k < 2; ++k) {
                    const Coord o = cb.origin + Coord(i * 8, j * 8, k * 8);
                    chiNb[i][j][k] = leafBits(chiTree, o);
                    if (restrictTo) restrictNb[i][j][k] = leafBits(restrictTo->tree(), o);
                }
        Bits corner[8], restrictCorner[8];
        Bits anyOn, allOn;
        for (int x = 0; x < 8; ++x) {
            anyOn.w[x] = 0;
            allOn.w[x] = ~std::uint64_t(0);
        }
        for (int c = 0; c < 8; ++c) {
            cornerBits(chiNb, cornerBit(c, 0), cornerBit(c, 1), cornerBit(c, 2), corner[c]);
            if (restrictTo) cornerBits(restrictNb, cornerBit(c, 0), cornerBit(c, 1), cornerBit(c, 2), restrictCorner[c]);
            for (int x = 0; x < 8; ++x) {
                anyOn.w[x] |= corner[c].w[x];
                allOn.w[x] &= corner[c].w[x];
            }
        }
        std::uint16_t rank = 0;
        for (int x = 0; x < 8; ++x) {
            cb.mixed.w[x] = anyOn.w[x] & ~allOn.w[x];
            cb.rankBefore[x] = rank;
            rank = std::uint16_t(rank + __builtin_popcountll(cb.mixed.w[x]));
        }
        cb.config.resize(rank);
        cb.included.resize(rank);
        cb.firstVertex.resize(rank);
        cb.vertices.reserve(rank + rank / 8);
        ValueNeighbourhood values;
        values.load(ctTree, cb.origin, 1, 3);  // leaves at origin + {0, 8}³
        std::uint16_t next = 0;
        for (int x = 0; x < 8; ++x) {
            std::uint64_t mixed = cb.mixed.w[x];
            std::size_t ci = cb.rankBefore[x];
            for (; mixed; ++ci) {
                const int bit = __builtin_ctzll(mixed);
                mixed &= mixed - 1;
                const int y = bit >> 3, z = bit & 7;
                unsigned config = 0;
                for (int c = 0; c < 8; ++c) config |= unsigned((corner[c].w[x] >> bit) & 1u) << c;
                cb.config[ci] = std::uint8_t(config);
                cb.firstVertex[ci] = next;
                // A crossed edge's bone corner is a boundary voxel; the cycle is meshed if that
                // voxel is in the restriction. The patch's vertex is the mass point of its
                // crossings (the crossings themselves are vertices too, on ρ = ρ0).
                float rho[8];
                for (int c = 0; c < 8; ++c)
                    rho[c] = values.at(x + cornerBit(c, 0), y + cornerBit(c, 1), z + cornerBit(c, 2));
                Vec3d sum[4] = {Vec3d(0.0), Vec3d(0.0), Vec3d(0.0), Vec3d(0.0)};
                int count[4] = {0, 0, 0, 0};
                unsigned included = 0;
                for (int i = 0; i < table.numCrossed[config]; ++i) {
                    const CellTable::Crossed& xe = table.crossed[config][i];
                    if (!restrictTo || ((restrictCorner[xe.bone].w[x] >> bit) & 1u)) included |= 1u << xe.cycle;
                    const double t = crossingFraction(rho[xe.bone], rho[xe.air], iso);
                    const Vec3d pp(cornerBit(xe.bone, 0), cornerBit(xe.bone, 1), cornerBit(xe.bone, 2));
                    const Vec3d qq(cornerBit(xe.air, 0), cornerBit(xe.air, 1), cornerBit(xe.air, 2));
                    sum[xe.cycle] += pp + (qq - pp) * t;
                    ++count[xe.cycle];
                }
                cb.included[ci] = std::uint8_t(included);
                for (int cycle = 0; cycle < table.numCycles[config]; ++cycle) {
                    if (!(included & (1u << cycle))) continue;
                    cb.vertices.push_back(cb.origin.asVec3d() + Vec3d(x, y, z) + sum[cycle] / double(count[cycle]));
                    ++next;
                }
            }
        }
    });
    scope.throwIfCancelled();
    std::uint64_t numCellVertices = 0;
    for (auto& cb : cells) {
        cb.vertexBase = numCellVertices;
        numCellVertices += cb.vertices.size();
    }

    SurfaceMesh out;
    Mesh& mesh = out.mesh;
    const openvdb::math::Transform& xform = ct.transform();
    mesh.points.resize(numCellVertices + numEdges);
    tbb::parallel_for(std::size_t(0), cells.size(), [&](std::size_t b) {
        const CellBlock& cb = cells[b];
        for (std::size_t i = 0; i < cb.vertices.size(); ++i)
            mesh.points[cb.vertexBase + i] = Vec3f(xform.indexToWorld(cb.vertices[i]));
    });

    // 3. Edge vertices and the four triangles of every edge, in owner-block order.
    mesh.triangles.resize(4 * numEdges);
    out.relation.edgeVoxel.resize(numEdges);
    out.relation.edgeDirection.resize(numEdges);
    const bool flip = isLeftHanded(xform);
    const auto findCells = [&](const Coord& origin) -> const CellBlock* {
        const auto it = std::lower_bound(cellOrigins.begin(), cellOrigins.end(), origin, lexLess);
        if (it == cellOrigins.end() || *it != origin) return nullptr;
        return &cells[std::size_t(it - cellOrigins.begin())];
    };
    using IndexLeaf = IndexGrid::TreeType::LeafNodeType;
    std::vector<IndexLeaf*> firstLeaves(numOwners, nullptr);
    tbb::parallel_for(std::size_t(0), numOwners, [&](std::size_t b) {
        if (!blockHasEdges[b] || progress.stopRequested()) return;
        const Coord o = ownerBlocks[b];
        BitNeighbourhood nb;
        nb.load(chiTree, o);
        Bits r;
        if (restrictTo) r = leafBits(restrictTo->tree(), o);
        BlockEdges be;
        blockEdges(nb, restrictTo ? &r : nullptr, be);
        ValueNeighbourhood values;
        values.load(ctTree, o, 0, 3);
        const CellBlock* around[8];
        for (int c = 0; c < 8; ++c)
            around[c] = findCells(o - Coord(cornerBit(c, 0) * kBlock, cornerBit(c, 1) * kBlock, cornerBit(c, 2) * kBlock));
        // m local to o, in [−1, 8)³: the cell block is chosen by the side of o it falls on.
        const auto cellVertex = [&](const Coord& m, int edgeId) -> std::uint32_t {
            const int bx = m.x() < 0, by = m.y() < 0, bz = m.z() < 0;
            const CellBlock* cb = around[cornerIndex(bx, by, bz)];
            ENGINE_ASSERT(cb, "mesh: missing cell block");
            const int mx = m.x() & 7, bit = ((m.y() & 7) << 3) | (m.z() & 7);
            ENGINE_ASSERT((cb->mixed.w[mx] >> bit) & 1u, "mesh: a cell around a crossed edge is not mixed");
            const std::size_t ci = cb->slot(mx, bit);
            const unsigned config = cb->config[ci];
            const int cycle = table.cycleOfEdge[config][edgeId];
            ENGINE_ASSERT(cycle >= 0 && (cb->included[ci] & (1u << cycle)), "mesh: edge not crossed in its cell");
            const unsigned before = cb->included[ci] & ((1u << cycle) - 1u);
            return std::uint32_t(cb->vertexBase + cb->firstVertex[ci] + std::bitset<4>(before).count());
        };
        auto* firstLeaf = new IndexLeaf(o, -1, false);
        std::uint64_t e = edgeOffset[b];
        for (int x = 0; x < 8; ++x) {
            std::uint64_t voxels = be.any.w[x];
            while (voxels) {
                const int bit = __builtin_ctzll(voxels);
                voxels &= voxels - 1;
                const Coord pl(x, bit >> 3, bit & 7);  // local to o
                const Coord p = o + pl;
                firstLeaf->setValueOn(openvdb::Index((x << 6) | bit), int(4 * e));
                std::int64_t edgeOfDirection[6];
                std::uint64_t nextEdge = e;
                for (int d = 0; d < 6; ++d)
                    edgeOfDirection[d] = ((be.edges[d].w[x] >> bit) & 1u) ? std::int64_t(nextEdge++) : -1;
                const auto isBone = [&](const Coord& c) { return nb.test(c.x(), c.y(), c.z()); };
                for (int d = 0; d < 6; ++d) {
                    if (edgeOfDirection[d] < 0) continue;
                    const Coord ql = pl + faceStep(d);
                    const std::uint64_t centre = numCellVertices + e;
                    const double t = crossingFraction(values.at(pl.x(), pl.y(), pl.z()),
                                                      values.at(ql.x(), ql.y(), ql.z()), iso);
                    mesh.points[centre] = Vec3f(xform.indexToWorld(p.asVec3d() + faceStep(d).asVec3d() * t));
                    const int a = d / 2;
                    const bool positive = (d % 2) == 0;
                    const Coord lo = positive ? pl : ql;
                    const int ab = (a + 1) % 3, ac = (a + 2) % 3;
                    static constexpr int kRing[4][2] = {{-1, -1}, {0, -1}, {0, 0}, {-1, 0}};
                    std::uint32_t ring[4];
                    for (int k = 0; k < 4; ++k) {
                        Coord m = lo;
                        m[ab] += kRing[k][0];
                        m[ac] += kRing[k][1];
                        ring[k] = cellVertex(m, cubeEdgeId(a, lo[ab] - m[ab], lo[ac] - m[ac]));
                    }
                    // Triangle k crosses the face between ring cells k and k+1; that face
                    // extends from the edge along (−c, +b, +c, −b).
                    static constexpr int kAcross[4][2] = {{2, -1}, {1, 1}, {2, 1}, {1, -1}};
                    // The ring runs counter-clockwise seen from +a: it faces +a as listed.
                    const bool reverse = positive == flip;
                    for (int k = 0; k < 4; ++k) {
                        const std::uint32_t v0 = ring[k], v1 = ring[(k + 1) % 4];
                        openvdb::Vec3I tri = reverse ? openvdb::Vec3I(std::uint32_t(centre), v1, v0)
                                                     : openvdb::Vec3I(std::uint32_t(centre), v0, v1);
                        // On a face with four crossed edges both surface curves may join the same
                        // two cell vertices; the quad (this crossing, cell vertex, the paired
                        // crossing at p, cell vertex) then takes its other diagonal, so each
                        // curve gets an edge of its own and the mesh stays manifold.
                        const int axis = kAcross[k][0] == 1 ? ab : ac;
                        Coord step(0);
                        step[axis] = kAcross[k][1];
                        if (!isBone(pl + step) && isBone(ql + step)) {
                            const std::int64_t e2 = edgeOfDirection[2 * axis + (kAcross[k][1] > 0 ? 0 : 1)];
                            ENGINE_ASSERT(e2 >= 0, "mesh: paired crossing missing");
                            tri[2] = std::uint32_t(numCellVertices + std::uint64_t(e2));
                        }
                        mesh.triangles[std::size_t(4 * e) + std::size_t(k)] = tri;
                    }
                    out.relation.edgeVoxel[e] = p;
                    out.relation.edgeDirection[e] = std::uint8_t(d);
                    ++e;
                }
            }
        }
        ENGINE_ASSERT(e == edgeOffset[b + 1], "mesh: edge count mismatch");
        firstLeaves[b] = firstLeaf;
    });
    if (progress.stopRequested()) {
        for (auto* leaf : firstLeaves) delete leaf;
        scope.throwIfCancelled();
    }
    auto first = IndexGrid::create(-1);
    copyVolumeInfo(chi, *first, "first_triangle");
    for (auto* leaf : firstLeaves)
        if (leaf) first->tree().addLeaf(leaf);
    out.relation.firstTriangle = first;
    return out;
}

SurfaceMesh keepLargestComponent(const SurfaceMesh& in, std::size_t* dropped) {
    const Mesh& m = in.mesh;
    const std::vector<char> keep = largestVertexConnectedPiece(m);
    SurfaceMesh out;
    std::vector<std::int64_t> remap(m.points.size(), -1);
    // Triangle t into `out`, with its vertices (each copied once, in first-use order).
    const auto copyTriangle = [&](std::size_t t) {
        openvdb::Vec3I tri = m.triangles[t];
        for (int c = 0; c < 3; ++c) {
            if (remap[tri[c]] < 0) {
                remap[tri[c]] = std::int64_t(out.mesh.points.size());
                out.mesh.points.push_back(m.points[tri[c]]);
            }
            tri[c] = std::uint32_t(remap[tri[c]]);
        }
        out.mesh.triangles.push_back(tri);
    };
    if (!in.sourceTriangle.empty()) {  // a cut mesh: triangle by triangle, the relation as it is
        out.relation = in.relation;
        for (std::size_t t = 0; t < m.triangles.size(); ++t) {
            if (!keep[t]) continue;
            copyTriangle(t);
            out.sourceTriangle.push_back(in.sourceTriangle[t]);
        }
        if (dropped) *dropped = m.triangles.size() - out.mesh.triangles.size();
        return out;
    }
    const std::size_t edges = in.relation.edgeVoxel.size();
    auto first = IndexGrid::create(-1);
    if (in.relation.firstTriangle) first->setTransform(in.relation.firstTriangle->transform().copy());
    auto acc = first->getAccessor();
    std::size_t kept = 0;
    for (std::size_t e = 0; e < edges; ++e) {
        const std::size_t t0 = e * GridTriangleRelation::kTrianglesPerEdge;
        if (!keep[t0]) continue;
        const Coord p = in.relation.edgeVoxel[e];
        const std::size_t newEdge = out.relation.edgeVoxel.size();
        if (newEdge == 0 || out.relation.edgeVoxel.back() != p)
            acc.setValue(p, int(newEdge * GridTriangleRelation::kTrianglesPerEdge));
        out.relation.edgeVoxel.push_back(p);
        out.relation.edgeDirection.push_back(in.relation.edgeDirection[e]);
        for (std::size_t k = 0; k < GridTriangleRelation::kTrianglesPerEdge; ++k) {
            copyTriangle(t0 + k);
            ++kept;
        }
    }
    if (in.relation.firstTriangle) {
        for (auto it = in.relation.firstTriangle->beginMeta(); it != in.relation.firstTriangle->endMeta(); ++it)
            first->insertMeta(it->first, *it->second);
        first->setName(in.relation.firstTriangle->getName());
    }
    out.relation.firstTriangle = first;
    if (dropped) *dropped = m.triangles.size() - kept;
    return out;
}

}  // namespace engine
