// SPDX-License-Identifier: Apache-2.0
// NIfTI-1/2 (.nii, .nii.gz, .hdr/.img) through nifticlib, streamed slice by slice.
#include "engine/core/atomic_output.h"
#include "engine/core/errors.h"
#include "engine/io/detail/gzip_reader.h"
#include "engine/io/detail/readers.h"

#include <nifti/nifti2_io.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <memory>
#include <sstream>
#include <vector>

namespace engine::detail {

namespace {

const char* niftiTypeName(int datatype) {
    switch (datatype) {
        case DT_INT8: return "int8";
        case DT_UINT8: return "uint8";
        case DT_INT16: return "int16";
        case DT_UINT16: return "uint16";
        case DT_INT32: return "int32";
        case DT_UINT32: return "uint32";
        case DT_FLOAT32: return "float32";
        case DT_FLOAT64: return "float64";
        default: return nullptr;
    }
}

struct NiftiImageDeleter {
    void operator()(nifti_image* nim) const { nifti_image_free(nim); }
};
using NiftiImagePtr = std::unique_ptr<nifti_image, NiftiImageDeleter>;

/// LPS = diag(-1, -1, 1) · RAS (NIfTI's world space is RAS+).
Vec3d rasToLps(const Vec3d& v) { return Vec3d(-v[0], -v[1], v[2]); }

bool isOrthogonal(const nifti_dmat44& m) {
    for (int a = 0; a < 3; ++a)
        for (int b = a + 1; b < 3; ++b) {
            double dot = 0, na = 0, nb = 0;
            for (int r = 0; r < 3; ++r) {
                dot += m.m[r][a] * m.m[r][b];
                na += m.m[r][a] * m.m[r][a];
                nb += m.m[r][b] * m.m[r][b];
            }
            if (!(na > 0 && nb > 0) || std::abs(dot) > 1e-4 * std::sqrt(na * nb)) return false;
        }
    return true;
}

/// What nifticlib forgives but a CT reader must not: a missing magic (nifticlib then reads the
/// file as ANALYZE 7.5) and non-positive pixdim (replaced by 1). Checked on the raw header.
void checkRawHeader(const std::string& path, const nifti_image& nim) {
    int version = 0;
    void* raw = nifti_read_header(path.c_str(), &version, 0);
    if (!raw) throw InvalidInput(path + ": cannot read the NIfTI header");
    double pixdim[3] = {1, 1, 1};
    std::string magic;
    if (version == 1) {
        const auto* h = static_cast<nifti_1_header*>(raw);
        for (int a = 0; a < 3; ++a) pixdim[a] = h->pixdim[a + 1];
        magic.assign(h->magic, strnlen(h->magic, 4));
    } else if (version == 2) {
        const auto* h = static_cast<nifti_2_header*>(raw);
        for (int a = 0; a < 3; ++a) pixdim[a] = h->pixdim[a + 1];
        magic.assign(h->magic, strnlen(h->magic, 4));
    }
    free(raw);
    if (magic != "n+1" && magic != "ni1" && magic != "n+2" && magic != "ni2")
        throw InvalidInput(path + ": bad magic '" + magic +
                           "' (expected 'n+1', 'ni1', 'n+2' or 'ni2'); not a NIfTI file");
    if (nim.sform_code > 0) return;  // the sform carries its own scaling, validated later
    for (int a = 0; a < 3; ++a) {
        if (!(pixdim[a] > 0.0)) {
            std::ostringstream msg;
            msg << path << ": voxel spacing must be positive and finite, got pixdim = ("
                << pixdim[0] << ", " << pixdim[1] << ", " << pixdim[2] << ") mm";
            throw InvalidInput(msg.str());
        }
    }
}

class NiftiSliceSource final : public SliceSource {
public:
    explicit NiftiSliceSource(const std::string& path) {
        mHeader.path = path;
        mHeader.format = CtFormat::Nifti;
        if (!std::filesystem::exists(path))
            throw IoError(path, "no such file");
        mNim.reset(nifti_image_read(path.c_str(), 0));
        if (!mNim)
            throw InvalidInput(path + ": not a readable NIfTI-1/2 file (bad magic, size or header)");
        nifti_image& nim = *mNim;
        checkRawHeader(path, nim);
        if (nim.nt > 1 || nim.nu > 1 || nim.nv > 1 || nim.nw > 1) {
            std::ostringstream msg;
            msg << path << ": has " << nim.ndim << " dimensions (" << nim.nx << " x " << nim.ny
                << " x " << nim.nz << " x " << nim.nt << "); expected one 3-D volume";
            throw InvalidInput(msg.str());
        }
        const char* type = niftiTypeName(nim.datatype);
        if (!type)
            throw InvalidInput(path + ": voxel type '" + nifti_datatype_string(nim.datatype) +
                               "' is not a scalar CT type");
        mHeader.storedType = type;
        mSlope = (std::isfinite(nim.scl_slope) && nim.scl_slope != 0.0) ? nim.scl_slope : 1.0;
        mIntercept = std::isfinite(nim.scl_inter) ? nim.scl_inter : 0.0;

        VolumeGeometry& g = mHeader.geometry;
        g.dims[0] = nim.nx;
        g.dims[1] = std::max<std::int64_t>(1, nim.ny);
        g.dims[2] = std::max<std::int64_t>(1, nim.nz);
        // NIfTI's rules: sform when its code is set, else qform, else pixdim alone.
        nifti_dmat44 m{};
        if (nim.sform_code > 0 && (isOrthogonal(nim.sto_xyz) || nim.qform_code <= 0)) {
            m = nim.sto_xyz;
            mHeader.orientationSource = "sform";
        } else if (nim.qform_code > 0) {
            m = nim.qto_xyz;
            mHeader.orientationSource = "qform";
            if (nim.sform_code > 0) mHeader.notes.push_back("sform is sheared; using qform");
        } else {
            for (int r = 0; r < 4; ++r)
                for (int c = 0; c < 4; ++c) m.m[r][c] = (r == c) ? 1.0 : 0.0;
            m.m[0][0] = nim.dx;
            m.m[1][1] = nim.dy;
            m.m[2][2] = nim.dz;
            mHeader.orientationSource = "pixdim";
            mHeader.notes.push_back("no sform/qform: orientation assumed RAS-aligned, origin 0");
        }
        for (int a = 0; a < 3; ++a) {
            const Vec3d col = rasToLps(Vec3d(m.m[0][a], m.m[1][a], m.m[2][a]));
            g.spacing[a] = col.length();
            for (int r = 0; r < 3; ++r)
                g.direction(r, a) = g.spacing[a] > 0 ? col[r] / g.spacing[a] : 0.0;
        }
        g.origin = rasToLps(Vec3d(m.m[0][3], m.m[1][3], m.m[2][3]));
        g.validate(path);
        mHeader.description = std::string(nim.descrip, strnlen(nim.descrip, sizeof nim.descrip));

        mSliceBytes = std::size_t(g.dims[0] * g.dims[1]) * std::size_t(nim.nbyper);
        mSwap = nim.byteorder != nifti_short_order() && nim.nbyper > 1;
        if (!nifti_is_gzfile(nim.iname)) {
            std::error_code ec;
            const auto size = std::filesystem::file_size(nim.iname, ec);
            const auto needed = std::uintmax_t(nim.iname_offset) +
                                std::uintmax_t(mSliceBytes) * std::uintmax_t(g.dims[2]);
            if (!ec && size < needed) {
                std::ostringstream msg;
                msg << "truncated: the header describes " << needed << " bytes, the file has "
                    << size;
                throw IoError(nim.iname, msg.str());
            }
        }
        mBuffer.resize(mSliceBytes);
    }
    ~NiftiSliceSource() override {
        if (mFile) znzclose(mFile);
    }

    const CtHeader& header() const override { return mHeader; }

    void readSlice(std::int64_t k, float* out) override {
        if ((!mFile && !mGzip) || k < mNext) reopen();
        while (mNext <= k) {
            const std::size_t got = mGzip ? mGzip->read(mBuffer.data(), mSliceBytes)
                                          : znzread(mBuffer.data(), 1, mSliceBytes, mFile);
            if (got != mSliceBytes) {
                std::ostringstream msg;
                msg << "truncated: voxel data ends in slice " << mNext << " of "
                    << mHeader.geometry.dims[2];
                throw IoError(mNim->iname, msg.str());
            }
            ++mNext;
        }
        const std::int64_t count = mHeader.geometry.dims[0] * mHeader.geometry.dims[1];
        if (mSwap) {
            if (mNim->nbyper == 2) nifti_swap_2bytes(count, mBuffer.data());
            if (mNim->nbyper == 4) nifti_swap_4bytes(count, mBuffer.data());
            if (mNim->nbyper == 8) nifti_swap_8bytes(count, mBuffer.data());
        }
        std::ostringstream where;
        where << mHeader.path << " slice " << k;
        storedToHu(mBuffer.data(), mHeader.storedType, count, mSlope, mIntercept, out, where.str());
    }

private:
    void reopen() {
        mNext = 0;
        if (nifti_is_gzfile(mNim->iname)) {
            // Voxel data of .nii.gz through ISA-L (detail/gzip_reader.h), not znzlib's zlib.
            mGzip = std::make_unique<GzipReader>(mNim->iname);
            if (!mGzip->skip(std::size_t(mNim->iname_offset)))
                throw IoError(mNim->iname, "truncated: the compressed file ends in its header");
            return;
        }
        if (mFile) znzclose(mFile);
        mFile = znzopen(mNim->iname, "rb", 0);
        if (znz_isnull(mFile)) throw IoError(mNim->iname, "cannot open voxel data");
        if (znzseek(mFile, mNim->iname_offset, SEEK_SET) < 0)
            throw IoError(mNim->iname, "cannot seek to the voxel data");
        mNext = 0;
    }

    CtHeader mHeader;
    NiftiImagePtr mNim;
    znzFile mFile = nullptr;
    std::unique_ptr<GzipReader> mGzip;
    std::int64_t mNext = 0;
    std::size_t mSliceBytes = 0;
    bool mSwap = false;
    double mSlope = 1.0, mIntercept = 0.0;
    std::vector<unsigned char> mBuffer;
};

}  // namespace

std::unique_ptr<SliceSource> openNiftiSource(const std::string& path) {
    return std::make_unique<NiftiSliceSource>(path);
}

void writeNifti(const std::string& path, SliceSource& source, Progress& progress) {
    const VolumeGeometry& g = source.header().geometry;
    const int64_t dims[8] = {3, g.dims[0], g.dims[1], g.dims[2], 1, 1, 1, 1};
    NiftiImagePtr nim(nifti_make_new_nim(dims, DT_INT16, 0));
    if (!nim) throw IoError(path, "cannot create a NIfTI header");
    nim->dx = nim->pixdim[1] = g.spacing[0];
    nim->dy = nim->pixdim[2] = g.spacing[1];
    nim->dz = nim->pixdim[3] = g.spacing[2];
    nim->xyz_units = NIFTI_UNITS_MM;
    nim->scl_slope = 1.0;
    nim->scl_inter = 0.0;
    // RAS matrix of index → world (NIfTI convention), from the LPS geometry.
    nifti_dmat44 ras{};
    for (int a = 0; a < 3; ++a) {
        Vec3d col(g.direction(0, a), g.direction(1, a), g.direction(2, a));
        col = rasToLps(col) * g.spacing[a];  // the same sign flip maps LPS → RAS
        for (int r = 0; r < 3; ++r) ras.m[r][a] = col[r];
    }
    const Vec3d o = rasToLps(g.origin);
    for (int r = 0; r < 3; ++r) ras.m[r][3] = o[r];
    ras.m[3][0] = ras.m[3][1] = ras.m[3][2] = 0.0;
    ras.m[3][3] = 1.0;
    nim->sform_code = NIFTI_XFORM_SCANNER_ANAT;
    nim->sto_xyz = ras;
    nim->sto_ijk = nifti_dmat44_inverse(ras);
    nim->qform_code = NIFTI_XFORM_SCANNER_ANAT;
    double qb, qc, qd, qx, qy, qz, dx, dy, dz, qfac;
    nifti_dmat44_to_quatern(ras, &qb, &qc, &qd, &qx, &qy, &qz, &dx, &dy, &dz, &qfac);
    nim->quatern_b = qb;
    nim->quatern_c = qc;
    nim->quatern_d = qd;
    nim->qoffset_x = qx;
    nim->qoffset_y = qy;
    nim->qoffset_z = qz;
    nim->qfac = qfac;
    nim->qto_xyz = nifti_quatern_to_dmat44(qb, qc, qd, qx, qy, qz, g.spacing[0], g.spacing[1],
                                           g.spacing[2], qfac);
    nim->qto_ijk = nifti_dmat44_inverse(nim->qto_xyz);
    std::strncpy(nim->descrip, source.header().description.c_str(), sizeof(nim->descrip) - 1);

    StagedOutput staged(path, StagedOutput::Kind::File);
    free(nim->fname);
    free(nim->iname);
    nim->fname = strdup(staged.tempPath().c_str());
    nim->iname = strdup(staged.tempPath().c_str());
    nim->nifti_type = NIFTI_FTYPE_NIFTI1_1;
    nim->iname_offset = 352;
    {
        // write_opts 2: write the header, leave the file open, write no data.
        znzFile fp = nifti_image_write_hdr_img2(nim.get(), 2, "wb", nullptr, nullptr);
        if (znz_isnull(fp)) throw IoError(path, "cannot write the NIfTI header");
        const std::int64_t count = g.dims[0] * g.dims[1];
        std::vector<float> slice(static_cast<std::size_t>(count));
        std::vector<std::int16_t> stored(static_cast<std::size_t>(count));
        bool ok = znztell(fp) == nim->iname_offset;
        ProgressScope scope(progress, "write nifti");
        for (std::int64_t k = 0; ok && k < g.dims[2]; ++k) {
            if (scope.stopRequested()) {
                znzclose(fp);
                scope.throwIfCancelled();
            }
            source.readSlice(k, slice.data());
            for (std::int64_t v = 0; v < count; ++v) stored[std::size_t(v)] = huToInt16(slice[v]);
            ok = znzwrite(stored.data(), 2, std::size_t(count), fp) == std::size_t(count);
            scope.setFraction(double(k + 1) / double(g.dims[2]));
        }
        if (Xznzclose(&fp) != 0) ok = false;
        if (!ok) throw IoError(path, "write failed (disk full?)");
    }
    staged.commit();
}

}  // namespace engine::detail
