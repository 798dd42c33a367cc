// SPDX-License-Identifier: Apache-2.0
// Dual contouring with an exact grid–triangle relation. Work is split over leaf nodes; every
// index (edge, vertex, triangle) comes from per-leaf counts and prefix sums in leaf order, so
// the mesh is identical for any number of threads.
#include "engine/meshing/dual_contouring.h"

#include "engine/core/errors.h"
#include "engine/core/mask_ops.h"
#include "engine/core/volume_info.h"

#include <openvdb/math/Mat3.h>
#include <openvdb/tools/Morphology.h>
#include <openvdb/tree/LeafManager.h>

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
    for (std::size_t t = std::size_t(first); t < insideVoxel.size() && insideVoxel[t] == p; ++t)
        out.push_back(std::uint32_t(t));
    return out;
}

namespace {

using CellTree = openvdb::Int64Grid::TreeType;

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
            bool crossed[12];
            for (int e = 0; e < 12; ++e) {
                const CubeEdge ce = cubeEdge(e);
                crossed[e] = bone(ce.corner0()) != bone(ce.corner1());
            }
            for (int f = 0; f < 3; ++f) {
                for (int side = 0; side < 2; ++side) {
                    int faceEdges[4], n = 0;
                    for (int e = 0; e < 12; ++e) {
                        const CubeEdge ce = cubeEdge(e);
                        if (ce.axis != f && ce.coordOn(f) == side && crossed[e]) faceEdges[n++] = e;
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
                if (!crossed[e]) continue;
                const int root = find(e);
                if (label[root] < 0) label[root] = cycles++;
                cycleOfEdge[config][e] = std::int8_t(label[root]);
            }
            numCycles[config] = std::uint8_t(cycles);
        }
    }
};

const CellTable& cellTable() {
    static const CellTable table;  // immutable after construction
    return table;
}

/// Packed per-cell data: first vertex index, the cycles that get a vertex, the configuration.
constexpr std::int64_t packCell(std::int64_t base, unsigned includedMask, unsigned config) {
    return (base << 16) | (std::int64_t(includedMask) << 8) | std::int64_t(config);
}
unsigned cellConfig(std::int64_t v) { return unsigned(v & 0xff); }
unsigned cellIncluded(std::int64_t v) { return unsigned((v >> 8) & 0xf); }
std::int64_t cellBase(std::int64_t v) { return v >> 16; }
std::int64_t vertexOfCycle(std::int64_t packed, int cycle) {
    const unsigned mask = cellIncluded(packed);
    return cellBase(packed) + std::bitset<4>(mask & ((1u << cycle) - 1u)).count();
}

struct Crossing {
    Vec3d position;  ///< index space
    Vec3d normal;    ///< unit ∇ρ direction (may be zero)
};

/// Crossing of ρ0 on the edge from bone voxel p to its neighbour q.
template <typename CtAccessor>
Crossing edgeCrossing(CtAccessor& ct, const Coord& p, const Coord& q, float iso) {
    const float rp = ct.getValue(p), rq = ct.getValue(q);
    double t = (rp == rq) ? 0.5 : double(iso - rp) / double(rq - rp);
    t = std::min(1.0, std::max(0.0, t));
    const auto gradient = [&](const Coord& x) {
        return Vec3d(0.5 * (ct.getValue(x.offsetBy(1, 0, 0)) - ct.getValue(x.offsetBy(-1, 0, 0))),
                     0.5 * (ct.getValue(x.offsetBy(0, 1, 0)) - ct.getValue(x.offsetBy(0, -1, 0))),
                     0.5 * (ct.getValue(x.offsetBy(0, 0, 1)) - ct.getValue(x.offsetBy(0, 0, -1))));
    };
    Crossing c;
    const Vec3d pp = p.asVec3d(), qq = q.asVec3d();
    c.position = pp + (qq - pp) * t;
    Vec3d n = gradient(p) * (1.0 - t) + gradient(q) * t;
    const double len = n.length();
    c.normal = len > 1e-12 ? n / len : Vec3d(0.0);
    return c;
}

/// Vertex of one surface patch in a cell: the QEF minimiser of the crossings' tangent planes
/// (truncated pseudo-inverse, relative to the mass point), or the mass point if that leaves the
/// cell's interior (a vertex on a cell face can be collinear with an edge crossing on that face
/// and give zero-area triangles) or if the cell reaches outside the volume, where the closing
/// cap's normals are not those of a surface.
Vec3d placeVertex(const std::vector<Crossing>& xs, const Vec3d& cellMin, bool useQef) {
    Vec3d mass(0.0);
    for (const auto& x : xs) mass += x.position;
    mass /= double(xs.size());
    if (!useQef) return mass;
    openvdb::math::Mat3d a;
    a.setZero();
    Vec3d b(0.0);
    for (const auto& x : xs) {
        const Vec3d& n = x.normal;
        for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 3; ++c) a(r, c) += n[r] * n[c];
        b += n * n.dot(x.position - mass);
    }
    openvdb::math::Mat3d q;
    Vec3d d;
    if (!openvdb::math::diagonalizeSymmetricMatrix(a, q, d)) return mass;
    const double dmax = std::max({std::abs(d[0]), std::abs(d[1]), std::abs(d[2])});
    if (dmax <= 0.0) return mass;
    Vec3d offset(0.0);
    for (int i = 0; i < 3; ++i) {
        if (std::abs(d[i]) < 0.1 * dmax) continue;  // truncate: keep the mass point there
        const Vec3d qi(q(0, i), q(1, i), q(2, i));
        offset += qi * (qi.dot(b) / d[i]);
    }
    const Vec3d v = mass + offset;
    constexpr double kInset = 0.05;  // voxels
    for (int ax = 0; ax < 3; ++ax)
        if (v[ax] < cellMin[ax] + kInset || v[ax] > cellMin[ax] + 1.0 - kInset) return mass;
    return v;
}

}  // namespace

SurfaceMesh dualContour(const CtGrid& ct, const ChiGrid& chi, const DualContouringParams& params,
                        const MaskGrid* restrictTo, Progress& progress) {
    if (!std::isfinite(params.isoValue)) throw InvalidInput("mesh: iso value must be finite");
    uniformVoxelSize(ct, "mesh");
    ProgressScope scope(progress, "mesh");
    const CellTable& table = cellTable();
    const float iso = params.isoValue;
    const CoordBBox volume = volumeIndexBox(chi);

    // Owners of grid edges: boundary voxels (restricted to `restrictTo`).
    MaskGrid::Ptr owners = innerBoundary(chi, "owners");
    if (restrictTo) owners->tree().topologyIntersection(restrictTo->tree());
    openvdb::tree::LeafManager<MaskTree> ownerLeaves(owners->tree());
    const std::size_t numOwnerLeaves = ownerLeaves.leafCount();

    // 1. Edges per owner leaf, in leaf order.
    std::vector<std::uint64_t> edgeOffset(numOwnerLeaves + 1, 0);
    ownerLeaves.foreach([&](const MaskTree::LeafNodeType& leaf, std::size_t idx) {
        auto acc = chi.getConstAccessor();
        std::uint64_t n = 0;
        for (auto it = leaf.cbeginValueOn(); it; ++it)
            for (const auto& d : kFaceNeighbours)
                if (!acc.isValueOn(it.getCoord().offsetBy(d[0], d[1], d[2]))) ++n;
        edgeOffset[idx + 1] = n;
    });
    std::partial_sum(edgeOffset.begin(), edgeOffset.end(), edgeOffset.begin());
    const std::uint64_t numEdges = edgeOffset.back();
    scope.throwIfCancelled();

    // 2. Cells around those edges: the owners' topology dilated by one voxel.
    auto cells = openvdb::Int64Grid::create(0);
    cells->tree().topologyUnion(owners->tree());
    openvdb::tools::dilateActiveValues(cells->tree(), 1, openvdb::tools::NN_FACE_EDGE_VERTEX,
                                       openvdb::tools::IGNORE_TILES);
    openvdb::tree::LeafManager<CellTree> cellLeaves(cells->tree());
    const std::size_t numCellLeaves = cellLeaves.leafCount();
    std::vector<std::uint64_t> vertexOffset(numCellLeaves + 1, 0);
    cellLeaves.foreach([&](CellTree::LeafNodeType& leaf, std::size_t idx) {
        if (progress.stopRequested()) return;
        auto chiAcc = chi.getConstAccessor();
        auto ownerAcc = owners->getConstAccessor();
        std::uint64_t n = 0;
        for (auto it = leaf.beginValueOn(); it; ++it) {
            const Coord m = it.getCoord();
            unsigned config = 0;
            for (int c = 0; c < 8; ++c)
                if (chiAcc.isValueOn(m.offsetBy(cornerBit(c, 0), cornerBit(c, 1), cornerBit(c, 2))))
                    config |= 1u << c;
            unsigned included = 0;
            if (config != 0 && config != 255) {
                for (int e = 0; e < 12; ++e) {
                    const int cycle = table.cycleOfEdge[config][e];
                    if (cycle < 0) continue;
                    const CubeEdge ce = cubeEdge(e);
                    const int boneCorner = ((config >> ce.corner0()) & 1) ? ce.corner0() : ce.corner1();
                    const Coord p = m.offsetBy(cornerBit(boneCorner, 0), cornerBit(boneCorner, 1),
                                               cornerBit(boneCorner, 2));
                    if (ownerAcc.isValueOn(p)) included |= 1u << cycle;
                }
            }
            if (included == 0) {
                it.setValueOff();
                continue;
            }
            it.setValue(packCell(0, included, config));
            n += std::bitset<4>(included).count();
        }
        vertexOffset[idx + 1] = n;
    });
    scope.throwIfCancelled();
    std::partial_sum(vertexOffset.begin(), vertexOffset.end(), vertexOffset.begin());
    const std::uint64_t numCellVertices = vertexOffset.back();

    SurfaceMesh out;
    Mesh& mesh = out.mesh;
    mesh.points.resize(numCellVertices + numEdges);
    const openvdb::math::Transform& xform = ct.transform();

    // 3. Cell vertices (QEF per cycle) and the cells' packed vertex bases.
    cellLeaves.foreach([&](CellTree::LeafNodeType& leaf, std::size_t idx) {
        if (progress.stopRequested()) return;
        auto ctAcc = ct.getConstAccessor();
        std::int64_t next = std::int64_t(vertexOffset[idx]);
        std::vector<Crossing> xs;
        for (auto it = leaf.beginValueOn(); it; ++it) {
            const Coord m = it.getCoord();
            const unsigned config = cellConfig(*it), included = cellIncluded(*it);
            it.setValue(packCell(next, included, config));
            for (int cycle = 0; cycle < table.numCycles[config]; ++cycle) {
                if (!(included & (1u << cycle))) continue;
                xs.clear();
                for (int e = 0; e < 12; ++e) {
                    if (table.cycleOfEdge[config][e] != cycle) continue;
                    const CubeEdge ce = cubeEdge(e);
                    const bool boneAt0 = (config >> ce.corner0()) & 1;
                    const int pc = boneAt0 ? ce.corner0() : ce.corner1();
                    const int qc = boneAt0 ? ce.corner1() : ce.corner0();
                    const Coord p = m.offsetBy(cornerBit(pc, 0), cornerBit(pc, 1), cornerBit(pc, 2));
                    const Coord q = m.offsetBy(cornerBit(qc, 0), cornerBit(qc, 1), cornerBit(qc, 2));
                    xs.push_back(edgeCrossing(ctAcc, p, q, iso));
                }
                const bool inside = volume.isInside(m) && volume.isInside(m.offsetBy(1, 1, 1));
                mesh.points[std::size_t(next)] =
                    xform.indexToWorld(placeVertex(xs, m.asVec3d(), inside));
                ++next;
            }
        }
    });
    scope.throwIfCancelled();

    // 4. Edge vertices and the four triangles of every edge, in owner-leaf order.
    mesh.triangles.resize(4 * numEdges);
    out.relation.insideVoxel.resize(4 * numEdges);
    out.relation.direction.resize(4 * numEdges);
    auto first = IndexGrid::create(-1);
    copyVolumeInfo(chi, *first, "first_triangle");
    first->tree().topologyUnion(owners->tree());
    const bool flip = isLeftHanded(xform);
    {
        openvdb::tree::LeafManager<IndexGrid::TreeType> firstLeaves(first->tree());
        ENGINE_ASSERT(firstLeaves.leafCount() == numOwnerLeaves, "mesh: leaf order mismatch");
        firstLeaves.foreach([&](IndexGrid::TreeType::LeafNodeType& leaf, std::size_t idx) {
            if (progress.stopRequested()) return;
            auto chiAcc = chi.getConstAccessor();
            auto ctAcc = ct.getConstAccessor();
            auto cellAcc = cells->getConstAccessor();
            ENGINE_ASSERT(ownerLeaves.leaf(idx).origin() == leaf.origin(),
                          "mesh: leaf order mismatch");
            std::uint64_t e = edgeOffset[idx];
            for (auto it = leaf.beginValueOn(); it; ++it) {
                const Coord p = it.getCoord();
                it.setValue(int(4 * e));
                // Edge index of each crossed direction of p (its edges are consecutive).
                std::int64_t edgeOfDirection[6];
                {
                    std::uint64_t next = e;
                    for (int d = 0; d < 6; ++d) {
                        const auto& off = kFaceNeighbours[std::size_t(d)];
                        edgeOfDirection[d] =
                            chiAcc.isValueOn(p.offsetBy(off[0], off[1], off[2])) ? -1 : std::int64_t(next++);
                    }
                }
                for (int d = 0; d < 6; ++d) {
                    if (edgeOfDirection[d] < 0) continue;
                    const auto& off = kFaceNeighbours[std::size_t(d)];
                    const Coord q = p.offsetBy(off[0], off[1], off[2]);
                    const std::uint64_t centre = numCellVertices + e;
                    mesh.points[centre] = xform.indexToWorld(edgeCrossing(ctAcc, p, q, iso).position);
                    const int a = d / 2;
                    const bool positive = (d % 2) == 0;
                    const Coord lo = positive ? p : q;
                    const int b = (a + 1) % 3, c = (a + 2) % 3;
                    static constexpr int kRing[4][2] = {{-1, -1}, {0, -1}, {0, 0}, {-1, 0}};
                    std::int64_t ring[4];
                    for (int k = 0; k < 4; ++k) {
                        Coord m = lo;
                        m[b] += kRing[k][0];
                        m[c] += kRing[k][1];
                        std::int64_t packed = 0;
                        const bool found = cellAcc.probeValue(m, packed);
                        ENGINE_ASSERT(found, "mesh: a cell around a crossed edge has no vertex");
                        (void)found;
                        const int edgeId = cubeEdgeId(a, lo[b] - m[b], lo[c] - m[c]);
                        const int cycle = table.cycleOfEdge[cellConfig(packed)][edgeId];
                        ENGINE_ASSERT(cycle >= 0, "mesh: edge not crossed in its cell");
                        ring[k] = vertexOfCycle(packed, cycle);
                    }
                    // Triangle k crosses the face between ring cells k and k+1; that face
                    // extends from the edge along this direction (−c, +b, +c, −b):
                    static constexpr int kAcross[4][2] = {{2, -1}, {1, 1}, {2, 1}, {1, -1}};
                    // The ring runs counter-clockwise seen from +a: it faces +a as listed.
                    const bool reverse = positive == flip;
                    for (int k = 0; k < 4; ++k) {
                        const std::size_t t = std::size_t(4 * e + std::uint64_t(k));
                        const auto v0 = std::uint32_t(ring[k]), v1 = std::uint32_t(ring[(k + 1) % 4]);
                        openvdb::Vec3I tri = reverse ? openvdb::Vec3I(std::uint32_t(centre), v1, v0)
                                                     : openvdb::Vec3I(std::uint32_t(centre), v0, v1);
                        // On a face with four crossed edges both surface curves may join the
                        // same two cell vertices; the quad (this crossing, cell vertex, the
                        // paired crossing at p, cell vertex) then takes its other diagonal, so
                        // each curve gets an edge of its own and the mesh stays manifold.
                        const int axis = kAcross[k][0] == 1 ? b : c;
                        Coord step(0);
                        step[axis] = kAcross[k][1];
                        if (!chiAcc.isValueOn(p + step) && chiAcc.isValueOn(q + step)) {
                            const int d2 = 2 * axis + (kAcross[k][1] > 0 ? 0 : 1);
                            const std::int64_t e2 = edgeOfDirection[d2];
                            ENGINE_ASSERT(e2 >= 0, "mesh: paired crossing missing");
                            tri = openvdb::Vec3I(tri[0], tri[1], std::uint32_t(numCellVertices + std::uint64_t(e2)));
                        }
                        mesh.triangles[t] = tri;
                        out.relation.insideVoxel[t] = p;
                        out.relation.direction[t] = std::uint8_t(d);
                    }
                    ++e;
                }
            }
        });
    }
    scope.throwIfCancelled();
    out.relation.firstTriangle = first;
    return out;
}

}  // namespace engine
