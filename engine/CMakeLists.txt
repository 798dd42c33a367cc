# SPDX-License-Identifier: Apache-2.0
add_library(engine STATIC
    core/abort_guard.cpp
    core/allocation_cap.cpp
    core/atomic_output.cpp
    core/dense_mask.cpp
    core/distance_transform.cpp
    core/mask_ops.cpp
    core/progress.cpp
    core/volume_info.cpp
    cutting/cutting_plane.cpp
    cutting/bone_sections.cpp
    cutting/region.cpp
    evolution/dense_reference.cpp
    fixture/cgal_backend.cpp
    fixture/fixture.cpp
    fixture/plate.cpp
    fixture/seat.cpp
    evolution/front_leaks.cpp
    evolution/outer_front.cpp
    evolution/outer_front_common.cpp
    holes/hole_filling.cpp
    io/ct_volume.cpp
    io/ct_writer.cpp
    io/dicom_io.cpp
    io/itk_io.cpp
    io/detail/gzip_reader.cpp
    io/nifti_io.cpp
    io/stored_values.cpp
    io/transform_io.cpp
    io/segmentation_io.cpp
    io/library_setup.cpp
    io/markups.cpp
    io/mesh_io.cpp
    io/metaimage_io.cpp
    io/vdb_io.cpp
    io/vdb_display.cpp
    meshing/display_mesh.cpp
    meshing/dual_contouring.cpp
    meshing/mesh_quality.cpp
    meshing/plane_clip.cpp
    meshing/self_intersections.cpp
    phantom/phantom.cpp
    pipeline/pipeline.cpp
    preview/render.cpp
    pipeline/stage_log.cpp
    volume/bone_mask.cpp
)
add_library(engine::engine ALIAS engine)
target_include_directories(engine PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(engine
    PUBLIC OpenVDB::openvdb TBB::tbb engine_options
    PRIVATE engine_warnings ${ITK_LIBRARIES} gdcmMSFF ${NIFTI2_LIBRARY} ${ZNZ_LIBRARY}
            ZLIB::ZLIB PkgConfig::ISAL nlohmann_json::nlohmann_json PNG::PNG PkgConfig::CAIRO ${TEEM_LIBRARY} PkgConfig::LIB3MF PkgConfig::ASSIMP
            CGAL::CGAL)
# Third-party headers are not ours to warn about.
target_include_directories(engine SYSTEM PRIVATE ${ITK_INCLUDE_DIRS} ${GDCM_INCLUDE_DIRS}
                           ${NIFTI_INCLUDE_DIR}/.. ${NIFTI_INCLUDE_DIR})
