// SPDX-License-Identifier: Apache-2.0
#include "engine/io/markups.h"

#include "engine/core/atomic_output.h"
#include "engine/core/errors.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>

namespace engine {

std::vector<MarkupPoint> readSlicerMarkups(const std::string& path, std::size_t minPoints) {
    std::ifstream in(path);
    if (!in) throw IoError(path, "cannot open the markups file");
    nlohmann::json doc;
    try {
        doc = nlohmann::json::parse(in);
    } catch (const nlohmann::json::exception& e) {
        throw InvalidInput(path + ": not valid JSON (" + e.what() + ")");
    }
    if (!doc.is_object() || !doc.contains("markups") || !doc["markups"].is_array())
        throw InvalidInput(path + ": not a 3D Slicer markups file (no \"markups\" list)");
    std::size_t most = 0;
    for (const auto& m : doc["markups"]) {
        if (!m.is_object() || !m.contains("controlPoints") || !m["controlPoints"].is_array()) continue;
        const auto& cps = m["controlPoints"];
        most = std::max(most, cps.size());
        if (cps.size() < minPoints) continue;
        if (m.contains("coordinateSystem") && !m["coordinateSystem"].is_string())
            throw InvalidInput(path + ": coordinateSystem must be a string (\"LPS\" or \"RAS\")");
        const std::string system = m.value("coordinateSystem", std::string("RAS"));
        if (system != "LPS" && system != "RAS")
            throw InvalidInput(path + ": coordinateSystem '" + system + "' is neither LPS nor RAS");
        std::vector<MarkupPoint> out;
        for (const auto& cp : cps) {
            if (!cp.is_object() || !cp.contains("position") || !cp["position"].is_array() ||
                cp["position"].size() != 3)
                throw InvalidInput(path + ": a control point has no 3-number \"position\"");
            MarkupPoint p;
            if (cp.contains("label") && cp["label"].is_string()) p.label = cp["label"].get<std::string>();
            for (int a = 0; a < 3; ++a) {
                const auto& v = cp["position"][std::size_t(a)];
                if (!v.is_number() || !std::isfinite(v.get<double>()))
                    throw InvalidInput(path + ": a control point position is not a finite number");
                p.lps[a] = v.get<double>();
            }
            if (system == "RAS") p.lps = Vec3d(-p.lps[0], -p.lps[1], p.lps[2]);
            out.push_back(p);
        }
        return out;
    }
    throw InvalidInput(path + ": needs a markup with at least " + std::to_string(minPoints) +
                       " control points, the largest has " + std::to_string(most));
}

void writeSlicerMarkups(const std::string& path, const std::vector<MarkupPoint>& points, bool overwrite) {
    nlohmann::json cps = nlohmann::json::array();
    for (std::size_t i = 0; i < points.size(); ++i)
        cps.push_back({{"id", std::to_string(i + 1)},
                       {"label", points[i].label},
                       {"position", {points[i].lps[0], points[i].lps[1], points[i].lps[2]}},
                       {"positionStatus", "defined"}});
    nlohmann::json doc = {
        {"@schema", "https://raw.githubusercontent.com/slicer/slicer/master/Modules/Loadable/Markups/Resources/Schema/markups-schema-v1.0.3.json#"},
        {"markups", {{{"type", "Fiducial"}, {"coordinateSystem", "LPS"}, {"coordinateUnits", "mm"},
                      {"controlPoints", cps}}}}};
    StagedOutput staged(path, StagedOutput::Kind::File, overwrite);
    {
        std::ofstream out(staged.tempPath());
        out << doc.dump(2) << "\n";
        if (!out) throw IoError(path, "write failed");
    }
    staged.commit();
}

}  // namespace engine
