// SPDX-License-Identifier: Apache-2.0
// Reading and rewriting single tags of DICOM files the tests made (GDCM), to build the odd
// series real scanners and anonymisers produce: tilted, irregular, mixed, without UIDs.
#pragma once

#include "engine/core/grid_types.h"

#include <gdcmAttribute.h>
#include <gdcmReader.h>
#include <gdcmWriter.h>
#include <gtest/gtest.h>

#include <cstdint>
#include <functional>
#include <sstream>
#include <string>

namespace testing_support {

/// Element (group, element) holding `value` with value representation `vr`, padded to an even
/// length as DICOM requires (UI with NUL, the others with a space).
inline gdcm::DataElement dicomText(std::uint16_t group, std::uint16_t element, const gdcm::VR& vr, const std::string& value) {
    std::string padded = value;
    if (padded.size() % 2) padded += vr == gdcm::VR::UI ? '\0' : ' ';
    gdcm::DataElement de(gdcm::Tag(group, element));
    de.SetByteValue(padded.c_str(), std::uint32_t(padded.size()));
    de.SetVR(vr);
    return de;
}

/// Rewrites `file` after `edit` changed its data set.
inline void editDicom(const std::string& file, const std::function<void(gdcm::DataSet&)>& edit) {
    gdcm::Reader r;
    r.SetFileName(file.c_str());
    ASSERT_TRUE(r.Read()) << file;
    edit(r.GetFile().GetDataSet());
    gdcm::Writer w;
    w.SetFile(r.GetFile());
    w.SetFileName(file.c_str());
    ASSERT_TRUE(w.Write()) << file;
}

/// Sets tag (group, element) of `file` to `value` with value representation `vr`.
inline void setDicomTag(const std::string& file, std::uint16_t group, std::uint16_t element, const std::string& value,
                        const gdcm::VR& vr) {
    editDicom(file, [&](gdcm::DataSet& ds) { ds.Replace(dicomText(group, element, vr, value)); });
}

/// The ImagePositionPatient (LPS mm) of `file`.
inline engine::Vec3d dicomPosition(const std::string& file) {
    gdcm::Reader r;
    r.SetFileName(file.c_str());
    EXPECT_TRUE(r.Read()) << file;
    gdcm::Attribute<0x0020, 0x0032> ipp;
    ipp.SetFromDataSet(r.GetFile().GetDataSet());
    return engine::Vec3d(ipp.GetValue(0), ipp.GetValue(1), ipp.GetValue(2));
}

/// Sets the ImagePositionPatient of `file`.
inline void setDicomPosition(const std::string& file, const engine::Vec3d& p) {
    std::ostringstream text;
    text.precision(10);
    text << p[0] << "\\" << p[1] << "\\" << p[2];
    setDicomTag(file, 0x0020, 0x0032, text.str(), gdcm::VR::DS);
}

}  // namespace testing_support
