// SPDX-License-Identifier: Apache-2.0
#include "engine/io/ct_writer.h"

#include "engine/core/errors.h"
#include "engine/io/detail/readers.h"
#include "engine/io/vdb_io.h"

#include <vector>

namespace engine {

namespace {
/// Presents a source's slices rounded to int16, as every other format stores them, so that a
/// .vdb written from the same source holds exactly the values the other formats hold.
class Int16RoundingSource final : public SliceSource {
public:
    explicit Int16RoundingSource(SliceSource& inner) : mInner(inner) {}
    const CtHeader& header() const override { return mInner.header(); }
    void readSlice(std::int64_t k, float* out) override {
        mInner.readSlice(k, out);
        const auto n = header().geometry.dims[0] * header().geometry.dims[1];
        for (std::int64_t v = 0; v < n; ++v) out[v] = float(detail::huToInt16(out[v]));
    }

private:
    SliceSource& mInner;
};
}  // namespace

void writeCtVolume(const std::string& path, CtFormat format, SliceSource& source,
                   const CtWriteOptions& options, Progress& progress) {
    source.header().geometry.validate("writer");
    const auto endsWith = [&](const char* s) {
        const std::string suffix(s);
        return path.size() >= suffix.size() &&
               path.compare(path.size() - suffix.size(), suffix.size(), suffix) == 0;
    };
    switch (format) {
        case CtFormat::Nifti:
            if (!endsWith(".nii") && !endsWith(".nii.gz"))
                throw InvalidInput(path + ": NIfTI output must end in .nii or .nii.gz");
            detail::writeNifti(path, source, progress);
            return;
        case CtFormat::Nrrd:
        case CtFormat::MetaImage:
            if (!endsWith(".nrrd") && !endsWith(".mha"))
                throw InvalidInput(path +
                                   ": NRRD/MetaImage output must be a single file ending in .nrrd "
                                   "or .mha (detached headers are not written)");
            detail::writeItk(path, format, source, progress);
            return;
        case CtFormat::Dicom: detail::writeDicom(path, source, options, progress); return;
        case CtFormat::Vdb: {
            if (!endsWith(".vdb")) throw InvalidInput(path + ": VDB output must end in .vdb");
            Int16RoundingSource rounded(source);
            CtGrid::Ptr ct = buildCtGrid(rounded, CtLoadParams{}, progress);
            writeVdb(path, {ct}, options.overwrite);
            return;
        }
    }
}

}  // namespace engine
