// SPDX-License-Identifier: Apache-2.0
// ctfix phantom: CT-like phantoms with known geometry (test oracle, demo input, benchmarks).
#include "engine/core/errors.h"
#include "engine/io/ct_writer.h"
#include "engine/phantom/phantom.h"
#include "tools/common/cli_helpers.h"
#include "tools/common/console_progress.h"
#include "tools/common/exit_codes.h"
#include "tools/common/output_set.h"
#include "tools/ctfix/commands.h"

#include <cmath>
#include <fstream>
#include <iostream>

namespace tools {

namespace {
struct PhantomOptions {
    std::string preset = "long-bone";
    std::vector<std::int64_t> size;  ///< empty: the preset's grid (phantomPresetDefaultGrid)
    std::vector<double> spacing;     ///< empty: the preset's spacing
    double obliqueDeg = 0.0;
    double noiseHu = -1.0;
    double blurMm = -1.0;
    std::uint64_t seed = 1;
    std::string sampling = "point";
    bool integerHu = false;
    double cortexMm = -1.0;
    double canalOffsetMm = 0.0, canalOffsetAngleDeg = 0.0;
    std::vector<double> foramina;  ///< empty: the preset's
    bool noSecondBone = false;
    engine::BoneShape shape;  ///< the picked long bone's shape (unset: the preset's)
    std::string out;
    std::string format;
    std::string compression = "none";
    bool shuffleNames = false;
    bool multiFrame = false;
    std::string truth;
    bool force = false;
};

engine::CtFormat parseFormat(const std::string& name, const std::string& out) {
    if (name.empty()) return engine::formatFromPath(out);
    if (name == "nifti") return engine::CtFormat::Nifti;
    if (name == "dicom") return engine::CtFormat::Dicom;
    if (name == "nrrd") return engine::CtFormat::Nrrd;
    if (name == "mha" || name == "metaimage") return engine::CtFormat::MetaImage;
    if (name == "vdb") return engine::CtFormat::Vdb;
    throw UsageError("--format must be nifti, dicom, nrrd, mha or vdb, got '" + name + "'");
}

int runPhantom(const PhantomOptions& o, const GlobalOptions& g) {
    ConsoleProgress progress(g.quiet);
    std::int64_t dims[3];
    engine::Vec3d spacing;
    engine::phantomPresetDefaultGrid(o.preset, dims, spacing);
    if (!o.size.empty()) {
        if (o.size.size() != 3) throw UsageError("--size expects NX,NY,NZ");
        for (int a = 0; a < 3; ++a) dims[a] = o.size[std::size_t(a)];
    }
    if (o.spacing.size() == 1)
        spacing = engine::Vec3d(o.spacing[0]);
    else if (!o.spacing.empty())
        spacing = toVec3(o.spacing, "--spacing");
    engine::PhantomParams params = engine::phantomPreset(o.preset, dims, spacing);
    params.obliqueDeg = o.obliqueDeg;
    if (o.noiseHu >= 0.0) params.noiseHu = o.noiseHu;
    if (o.blurMm >= 0.0) params.blurMm = o.blurMm;
    params.seed = o.seed;
    if (o.sampling == "box")
        params.sampling = engine::PhantomSampling::Box;
    else if (o.sampling != "point")
        throw UsageError("--sampling must be point or box, got '" + o.sampling + "'");
    params.integerHu = o.integerHu;
    if (o.cortexMm >= 0.0 || !o.foramina.empty() || o.canalOffsetMm != 0.0) {
        if (params.longBones.empty() || !params.longBones[0].hasCanal)
            throw UsageError("--cortex, --foramina and --canal-offset apply to the long-bone presets, not to '" +
                             o.preset + "'");
        engine::LongBoneParams& bone = params.longBones[0];
        if (o.cortexMm >= 0.0) {
            if (!(o.cortexMm > 0.0 && o.cortexMm < bone.outerRadiusMm))
                throw UsageError("--cortex must be between 0 and the bone's outer radius (" +
                                 std::to_string(bone.outerRadiusMm) + " mm), got " + std::to_string(o.cortexMm));
            bone.cortexMm = o.cortexMm;
        }
        if (o.canalOffsetMm != 0.0) {
            if (!(o.canalOffsetMm > 0.0 && o.canalOffsetMm < bone.cortexMm))
                throw UsageError("--canal-offset must be between 0 and the cortex (" + std::to_string(bone.cortexMm) +
                                 " mm), got " + std::to_string(o.canalOffsetMm));
            if (!std::isfinite(o.canalOffsetAngleDeg))
                throw UsageError("--canal-offset-angle must be a finite angle in degrees");
            bone.canalOffsetMm = o.canalOffsetMm;
            bone.canalOffsetAngleDeg = o.canalOffsetAngleDeg;
        }
        if (!o.foramina.empty()) {
            std::vector<engine::PhantomHole> holes;
            for (const auto& h : bone.holes)
                if (h.diameterMm < 0.5 * bone.outerRadiusMm) holes.push_back(h);  // the foramina, not a defect
            if (o.foramina.size() > holes.size())
                throw UsageError("--foramina: the preset has " + std::to_string(holes.size()) + " foramina, got " +
                                 std::to_string(o.foramina.size()) + " diameters");
            for (std::size_t i = 0; i < o.foramina.size(); ++i) {
                if (!(o.foramina[i] > 0.0)) throw UsageError("--foramina: diameters must be positive");
                for (auto& h : bone.holes)
                    if (h.stationMm == holes[i].stationMm && h.angleDeg == holes[i].angleDeg) h.diameterMm = o.foramina[i];
            }
        }
    }
    try {
        engine::reshapePickedBone(params, o.shape);
    } catch (const engine::InvalidInput& e) {
        throw UsageError(e.what());
    }
    if (o.noSecondBone && params.longBones.size() > 1) params.longBones.resize(1);
    engine::Phantom phantom(params);

    const engine::CtFormat format = parseFormat(o.format, o.out);
    engine::CtWriteOptions w;
    if (o.compression == "jpeg-lossless")
        w.dicomCompression = engine::DicomCompression::JpegLossless;
    else if (o.compression == "jpeg2000")
        w.dicomCompression = engine::DicomCompression::Jpeg2000Lossless;
    else if (o.compression != "none")
        throw UsageError("--dicom-compression must be none, jpeg-lossless or jpeg2000");
    w.shuffleDicomNames = o.shuffleNames;
    w.dicomMultiFrame = o.multiFrame;
    if (o.multiFrame && format != engine::CtFormat::Dicom) throw UsageError("--dicom-multi-frame needs --format dicom");
    w.seed = o.seed;
    const std::string truthPath = o.truth.empty() ? o.out + ".json" : o.truth;

    OutputSet outputs(o.force);
    const std::string volumeTemp = outputs.add(
        o.out, format == engine::CtFormat::Dicom ? engine::StagedOutput::Kind::Directory
                                                 : engine::StagedOutput::Kind::File);
    const std::string truthTemp = outputs.add(truthPath);
    if (format == engine::CtFormat::Dicom) {
        // The staged folder exists already; the writer stages its own files inside it.
        w.overwrite = true;
    }
    engine::writeCtVolume(volumeTemp, format, phantom, w, progress);
    {
        std::ofstream out(truthTemp);
        out << phantom.describeJson() << "\n";
        if (!out) throw engine::IoError(truthPath, "write failed");
    }
    outputs.commitAll();
    std::cout << "phantom '" << o.preset << "' " << dims[0] << "x" << dims[1] << "x" << dims[2]
              << " written to " << o.out << " (" << engine::toString(format) << ")\n"
              << "geometry and suggested picks: " << truthPath << "\n";
    return kExitOk;
}
}  // namespace

void addPhantomCommand(CLI::App& app, GlobalOptions& globals, Runner& runner) {
    auto o = std::make_shared<PhantomOptions>();
    auto* sub = app.add_subcommand("phantom", "Generate a CT phantom with known geometry");
    std::string presets;
    for (const auto& n : engine::phantomPresetNames()) presets += (presets.empty() ? "" : ", ") + n;
    sub->add_option("--preset", o->preset, "Preset: " + presets)->capture_default_str();
    sub->add_option("--size", o->size, "Voxels NX,NY,NZ (default 128,128,160; full-body: 512,512,2000)")
        ->delimiter(',')->expected(3);
    sub->add_option("--spacing", o->spacing, "Voxel spacing in mm: S or SX,SY,SZ (default 0.6; full-body: 0.8,0.8,1)")
        ->delimiter(',')->expected(1, 3);
    sub->add_option("--oblique", o->obliqueDeg, "Tilt of the volume axes about L, degrees");
    sub->add_option("--noise", o->noiseHu, "Noise σ in HU (default 15)");
    sub->add_option("--blur", o->blurMm, "Partial-volume blur σ in mm (default 0.5)");
    sub->add_option("--seed", o->seed, "Noise seed")->capture_default_str();
    sub->add_option("--sampling", o->sampling,
                    "point: the value at each voxel centre; box: the mean over each voxel (partial volume)")
        ->capture_default_str();
    sub->add_flag("--integer-hu", o->integerHu, "Round values to whole HU, as scanners store them");
    sub->add_option("--cortex", o->cortexMm, "Cortical thickness of the picked long bone, mm");
    sub->add_option("--canal-offset", o->canalOffsetMm,
                    "An eccentric canal: its axis shifted this far, mm (less than the cortex), so that the cortex "
                    "is that much thinner on one side");
    sub->add_option("--canal-offset-angle", o->canalOffsetAngleDeg,
                    "The side the canal is shifted towards, degrees around the bone (the foramina's angles; default 0)");
    sub->add_option("--foramina", o->foramina, "Diameters of the picked bone's foramina, mm (D1,D2,…)")
        ->delimiter(',');
    sub->add_flag("--no-second-bone", o->noSecondBone, "Leave out the neighbouring bone");
    sub->add_option("--radius", o->shape.radiusMm, "Outer radius of the picked long bone, mm");
    sub->add_option("--radius-variation", o->shape.radiusVariation,
                    "Relative amplitude of its radius wave along the axis, 0..0.5 (a wavy shaft)");
    sub->add_option("--wavelength", o->shape.wavelengthMm, "Wavelength of that radius wave, mm");
    sub->add_option("--taper", o->shape.taperPerMm, "Radius change per mm along the axis (a tapered shaft)");
    sub->add_option("--half-length", o->shape.halfLengthMm,
                    "The bone runs this far either way from its centre, mm (default: out of the volume)");
    sub->add_option("--bend", o->shape.bendMm,
                    "Sagitta of the axis curve over the bone's length, mm (a bowed shaft; curvature 2·bend/half-length²)");
    sub->add_option("--ellipticity", o->shape.ellipticity, "Elliptic section: radius × (1 + e·cos 2φ), |e| ≤ 0.5");
    sub->add_option("--bar-thickness", o->shape.barThicknessMm,
                    "bar: a flat plate of bone this thick (mm) instead of a square bar (a site that is not a shaft)");
    sub->add_option("--contact-length", o->shape.contactLengthMm,
                    "touching-bones: length along the picked bone over which the neighbour touches it, mm (default 3)");
    sub->add_option("--joint-gap", o->shape.jointGapMm,
                    "joint: gap between the picked bone's head and its partner's socket, mm, 0..3 (default 0.5)");
    sub->add_option("--flexion", o->shape.flexionDeg,
                    "joint: angle between the picked bone and its partner, degrees, 0..60 (default 25)");
    sub->add_option("--pick-distance", o->shape.pickDistanceMm,
                    "Distance along the axis between the suggested picks, mm (default: about half the volume)");
    sub->add_option("--out", o->out, "Output file (.nii, .nii.gz, .nrrd, .mha, .vdb) or DICOM folder")
        ->required();
    sub->add_option("--format", o->format, "nifti, dicom, nrrd, mha or vdb (default: from --out)");
    sub->add_option("--dicom-compression", o->compression, "none, jpeg-lossless or jpeg2000")
        ->capture_default_str();
    sub->add_flag("--shuffle-names", o->shuffleNames, "DICOM: random file names, frames in random order (tests sorting)");
    sub->add_flag("--dicom-multi-frame", o->multiFrame,
                  "DICOM: one Enhanced CT multi-frame file instead of a file per slice");
    sub->add_option("--truth", o->truth, "Geometry JSON (default: <out>.json)");
    sub->add_flag("--force", o->force, "Replace existing outputs");
    addGlobalOptions(*sub, globals);
    sub->callback([o, &globals, &runner] { runner = [o, &globals] { return runPhantom(*o, globals); }; });
}

}  // namespace tools
