// SPDX-License-Identifier: Apache-2.0
#include "engine/io/markups.h"

#include "engine/core/atomic_output.h"
#include "engine/core/errors.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

namespace engine {

namespace {

std::string pointName(std::size_t index, const std::string& label) {
    return "control point " + std::to_string(index + 1) + (label.empty() ? "" : " ('" + label + "')");
}

std::string tooFew(const std::string& path, std::size_t minPoints, std::size_t most) {
    return path + ": needs a markup with at least " + std::to_string(minPoints) +
           " control points with a defined position, the largest has " + std::to_string(most);
}

/// Slicer's older fiducial list (.fcsv): '#' header lines (CoordinateSystem = LPS/RAS, or 0 = RAS,
/// 1 = LPS; RAS when absent, as Slicer 4 wrote them), then id,x,y,z,…,label,… per point.
std::vector<MarkupPoint> readFcsv(const std::string& path, std::size_t minPoints) {
    std::ifstream in(path);
    if (!in) throw IoError(path, "cannot open the markups file");
    bool lps = false;
    std::vector<std::string> columns = {"id", "x", "y", "z", "ow", "ox", "oy", "oz", "vis", "sel", "lock", "label"};
    std::vector<MarkupPoint> out;
    std::string line;
    std::size_t row = 0;
    while (std::getline(in, line)) {
        if (!line.empty() && line.back() == '\r') line.pop_back();
        if (line.empty()) continue;
        if (line[0] == '#') {
            const auto eq = line.find('=');
            if (eq == std::string::npos) continue;
            auto trim = [](std::string v) {
                const auto a = v.find_first_not_of(" \t"), b = v.find_last_not_of(" \t");
                return a == std::string::npos ? std::string() : v.substr(a, b - a + 1);
            };
            const std::string key = trim(line.substr(1, eq - 1)), value = trim(line.substr(eq + 1));
            if (key == "CoordinateSystem") {
                if (value == "LPS" || value == "1")
                    lps = true;
                else if (value == "RAS" || value == "0")
                    lps = false;
                else
                    throw InvalidInput(path + ": CoordinateSystem '" + value + "' is neither LPS nor RAS");
            } else if (key == "columns") {
                columns.clear();
                std::stringstream cs(value);
                for (std::string c; std::getline(cs, c, ',');) columns.push_back(trim(c));
            }
            continue;
        }
        std::vector<std::string> cells;
        std::stringstream ls(line);
        for (std::string c; std::getline(ls, c, ',');) cells.push_back(c);
        const auto column = [&](const std::string& name) -> const std::string* {
            for (std::size_t i = 0; i < columns.size(); ++i)
                if (columns[i] == name) return i < cells.size() ? &cells[i] : nullptr;
            return nullptr;
        };
        MarkupPoint p;
        if (const std::string* label = column("label")) p.label = *label;
        const char* axes[3] = {"x", "y", "z"};
        for (int a = 0; a < 3; ++a) {
            const std::string* cell = column(axes[a]);
            char* endp = nullptr;
            const double v = cell ? std::strtod(cell->c_str(), &endp) : NAN;
            if (!cell || endp == cell->c_str() || *endp != '\0' || !std::isfinite(v))
                throw InvalidInput(path + ": " + pointName(row, p.label) + " has no finite " + axes[a] + " coordinate");
            p.lps[a] = v;
        }
        if (!lps) p.lps = Vec3d(-p.lps[0], -p.lps[1], p.lps[2]);
        out.push_back(p);
        ++row;
    }
    if (out.size() < minPoints) throw InvalidInput(tooFew(path, minPoints, out.size()));
    return out;
}

}  // namespace

std::vector<MarkupPoint> readSlicerMarkups(const std::string& path, std::size_t minPoints) {
    if (path.size() >= 5 && path.compare(path.size() - 5, 5, ".fcsv") == 0) return readFcsv(path, minPoints);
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
        // As Slicer 5 reads them: LPS unless the file says RAS (the schema's default), in mm
        // unless it says um.
        if (m.contains("coordinateSystem") && !m["coordinateSystem"].is_string())
            throw InvalidInput(path + ": coordinateSystem must be a string (\"LPS\" or \"RAS\")");
        const std::string system = m.value("coordinateSystem", std::string("LPS"));
        if (system != "LPS" && system != "RAS")
            throw InvalidInput(path + ": coordinateSystem '" + system + "' is neither LPS nor RAS");
        if (m.contains("coordinateUnits") && !m["coordinateUnits"].is_string())
            throw InvalidInput(path + ": coordinateUnits must be a string (\"mm\" or \"um\")");
        const std::string units = m.value("coordinateUnits", std::string("mm"));
        if (units != "mm" && units != "um")
            throw InvalidInput(path + ": coordinateUnits '" + units + "' is neither mm nor um");
        const double scale = units == "um" ? 1e-3 : 1.0;
        std::vector<MarkupPoint> out;
        const auto& cps = m["controlPoints"];
        for (std::size_t i = 0; i < cps.size(); ++i) {
            const auto& cp = cps[i];
            MarkupPoint p;
            if (cp.is_object() && cp.contains("label") && cp["label"].is_string()) p.label = cp["label"].get<std::string>();
            if (!cp.is_object())
                throw InvalidInput(path + ": " + pointName(i, p.label) + " is not an object");
            // Only placed points: Slicer writes an unplaced one as "undefined" (its position ""),
            // one being placed as "preview".
            if (cp.contains("positionStatus")) {
                if (!cp["positionStatus"].is_string())
                    throw InvalidInput(path + ": " + pointName(i, p.label) + ": positionStatus must be a string");
                const std::string status = cp["positionStatus"].get<std::string>();
                if (status == "undefined" || status == "preview") continue;
                if (status != "defined")
                    throw InvalidInput(path + ": " + pointName(i, p.label) + ": positionStatus '" + status +
                                       "' is none of defined, preview, undefined");
            }
            if (!cp.contains("position") || !cp["position"].is_array() || cp["position"].size() != 3)
                throw InvalidInput(path + ": " + pointName(i, p.label) + " has no 3-number \"position\"");
            for (int a = 0; a < 3; ++a) {
                const auto& v = cp["position"][std::size_t(a)];
                if (!v.is_number() || !std::isfinite(v.get<double>()))
                    throw InvalidInput(path + ": " + pointName(i, p.label) + ": its position is not 3 finite numbers");
                p.lps[a] = v.get<double>() * scale;
            }
            if (system == "RAS") p.lps = Vec3d(-p.lps[0], -p.lps[1], p.lps[2]);
            out.push_back(p);
        }
        most = std::max(most, out.size());
        if (out.size() >= minPoints) return out;
    }
    throw InvalidInput(tooFew(path, minPoints, most));
}

namespace {

constexpr const char* kMarkupsSchema =
    "https://raw.githubusercontent.com/slicer/slicer/master/Modules/Loadable/Markups/Resources/Schema/"
    "markups-schema-v1.0.3.json#";

void writeJsonStaged(const std::string& path, const nlohmann::json& doc, bool overwrite) {
    StagedOutput staged(path, StagedOutput::Kind::File, overwrite);
    {
        std::ofstream out(staged.tempPath());
        out << doc.dump(2) << "\n";
        if (!out) throw IoError(path, "write failed");
    }
    staged.commit();
}

}  // namespace

void writeSlicerPlane(const std::string& path, const MarkupPlane& plane, bool overwrite) {
    if (!(plane.normal.length() > 1e-12)) throw InvalidInput(path + ": the plane '" + plane.label + "' has no normal");
    const Vec3d n = plane.normal.unit();
    // The plane's x axis: the LPS axis least along n, made ⊥ n; y = n × x, so x × y = n.
    int least = 0;
    for (int a = 1; a < 3; ++a)
        if (std::abs(n[a]) < std::abs(n[least])) least = a;
    Vec3d e(0.0);
    e[least] = 1.0;
    const Vec3d x = (e - n * e.dot(n)).unit(), y = n.cross(x), c = plane.centre;
    const double h = 0.5 * plane.sizeMm;
    const nlohmann::json baseToNode = {x[0], y[0], n[0], c[0], x[1], y[1], n[1], c[1],
                                       x[2], y[2], n[2], c[2], 0.0,  0.0,  0.0,  1.0};
    nlohmann::json markup = {{"type", "Plane"},
                             {"name", plane.label},
                             {"coordinateSystem", "LPS"},
                             {"coordinateUnits", "mm"},
                             {"locked", true},
                             {"planeType", "pointNormal"},
                             {"sizeMode", "absolute"},
                             {"autoScalingFactor", 1.0},
                             {"baseToNode", baseToNode},
                             {"size", {plane.sizeMm, plane.sizeMm, 0.0}},
                             {"planeBounds", {-h, h, -h, h}},
                             {"controlPoints", nlohmann::json::array({nlohmann::json{{"id", "1"},
                                                                                   {"label", plane.label},
                                                                                   {"position", {c[0], c[1], c[2]}},
                                                                                   {"positionStatus", "defined"}}})}};
    nlohmann::json doc = nlohmann::json::object();
    doc["@schema"] = kMarkupsSchema;
    doc["markups"] = nlohmann::json::array({markup});
    writeJsonStaged(path, doc, overwrite);
}

void writeSlicerMarkups(const std::string& path, const std::vector<MarkupPoint>& points, bool overwrite) {
    nlohmann::json cps = nlohmann::json::array();
    for (std::size_t i = 0; i < points.size(); ++i)
        cps.push_back({{"id", std::to_string(i + 1)},
                       {"label", points[i].label},
                       {"position", {points[i].lps[0], points[i].lps[1], points[i].lps[2]}},
                       {"positionStatus", "defined"}});
    writeJsonStaged(path,
                    {{"@schema", kMarkupsSchema},
                     {"markups", {{{"type", "Fiducial"}, {"coordinateSystem", "LPS"}, {"coordinateUnits", "mm"},
                                   {"controlPoints", cps}}}}},
                    overwrite);
}

}  // namespace engine
