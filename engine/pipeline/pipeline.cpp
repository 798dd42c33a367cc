// SPDX-License-Identifier: Apache-2.0
#include "engine/pipeline/pipeline.h"

#include "engine/core/errors.h"

#include <openvdb/tools/Count.h>

#include <sstream>

namespace engine {

VolumeStages runVolumeStages(const VolumeJob& job, StageLog& log, Progress& progress) {
    validate(job.threshold);
    VolumeStages v;
    CtLoadParams load = job.load;
    load.boneBandThreshold = job.threshold.boneThreshold;
    auto source = openCtSource(job.ctPath, load);
    v.header = source->header();
    v.ct = log.run("load", [&] { return buildCtGrid(*source, load, progress); });
    source.reset();
    v.chi = log.run("threshold", [&] { return threshold(*v.ct, job.threshold, progress); });
    if (v.chi->empty()) {
        const auto range = openvdb::tools::minMax(v.ct->tree());
        std::ostringstream msg;
        msg << "--threshold " << job.threshold.boneThreshold << " HU: no voxel of " << job.ctPath
            << " reaches it (CT values range from " << range.min() << " to " << range.max()
            << " HU); choose a lower bone threshold";
        throw InvalidInput(msg.str());
    }
    v.boundary = log.run("boundary", [&] { return boundaryPoints(*v.chi, progress); });
    return v;
}

MeshResult runMesh(const VolumeJob& job, StageLog& log, Progress& progress) {
    MeshResult r;
    r.volume = runVolumeStages(job, log, progress);
    DualContouringParams dc;
    dc.isoValue = job.threshold.boneThreshold;
    r.surface = log.run("mesh", [&] { return dualContour(*r.volume.ct, *r.volume.chi, dc, nullptr, progress); });
    r.quality = analyzeMesh(r.surface.mesh);
    return r;
}

}  // namespace engine
