// SPDX-License-Identifier: Apache-2.0
#include "tools/common/report_page.h"

#include "engine/core/errors.h"
#include "engine/preview/render.h"
#include "tools/common/cli_helpers.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>

// The page's assets, embedded at build time (cmake/embed_files.cmake): three.js and its orbit
// controls from Debian's libjs-three, the viewer and style sheet beside this file, docs/errors.md.
namespace tools::assets {
extern const unsigned char kThreeJs[];
extern const std::size_t kThreeJsSize;
extern const unsigned char kOrbitControlsJs[];
extern const std::size_t kOrbitControlsJsSize;
extern const unsigned char kViewerJs[];
extern const std::size_t kViewerJsSize;
extern const unsigned char kPageCss[];
extern const std::size_t kPageCssSize;
extern const unsigned char kErrorsMd[];
extern const std::size_t kErrorsMdSize;
}  // namespace tools::assets

namespace tools {

namespace {

std::string asset(const unsigned char* bytes, std::size_t size) {
    return std::string(reinterpret_cast<const char*>(bytes), size);
}

std::string escapeHtml(const std::string& s) {
    std::string out;
    out.reserve(s.size());
    for (const char c : s) {
        switch (c) {
            case '&': out += "&amp;"; break;
            case '<': out += "&lt;"; break;
            case '>': out += "&gt;"; break;
            case '"': out += "&quot;"; break;
            default: out += c;
        }
    }
    return out;
}

/// Markdown inline text as HTML: `code` spans, [text](link) as its text, the rest escaped.
std::string inlineMarkdown(const std::string& md) {
    std::string out;
    bool code = false;
    for (std::size_t i = 0; i < md.size(); ++i) {
        const char c = md[i];
        if (c == '`') {
            out += code ? "</code>" : "<code>";
            code = !code;
            continue;
        }
        if (!code && c == '[') {
            const std::size_t close = md.find("](", i);
            const std::size_t end = close == std::string::npos ? close : md.find(')', close);
            if (end != std::string::npos) {
                out += escapeHtml(md.substr(i + 1, close - i - 1));
                i = end;
                continue;
            }
        }
        out += escapeHtml(std::string(1, c));
    }
    if (code) out += "</code>";
    return out;
}

std::string base64(const void* data, std::size_t size) {
    static const char* table = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    const auto* p = static_cast<const unsigned char*>(data);
    std::string out;
    out.resize((size + 2) / 3 * 4);
    std::size_t o = 0, i = 0;
    for (; i + 2 < size; i += 3) {
        const unsigned v = (unsigned(p[i]) << 16) | (unsigned(p[i + 1]) << 8) | unsigned(p[i + 2]);
        out[o++] = table[(v >> 18) & 63];
        out[o++] = table[(v >> 12) & 63];
        out[o++] = table[(v >> 6) & 63];
        out[o++] = table[v & 63];
    }
    if (i < size) {
        const unsigned v = (unsigned(p[i]) << 16) | (i + 1 < size ? unsigned(p[i + 1]) << 8 : 0u);
        out[o++] = table[(v >> 18) & 63];
        out[o++] = table[(v >> 12) & 63];
        out[o++] = i + 1 < size ? table[(v >> 6) & 63] : '=';
        out[o++] = '=';
    }
    return out;
}

std::string hexColour(const engine::Vec3f& c) {
    char buf[8];
    std::snprintf(buf, sizeof buf, "#%02x%02x%02x", int(std::lround(255 * c[0])), int(std::lround(255 * c[1])),
                  int(std::lround(255 * c[2])));
    return buf;
}

/// `j[key]` as text when `j` is an object holding a string there, else `fallback`: the page
/// shows whatever report.json holds and never fails on an unexpected value.
std::string textOf(const nlohmann::json& j, const char* key, const std::string& fallback = {}) {
    return j.is_object() && j.contains(key) && j[key].is_string() ? j[key].get<std::string>() : fallback;
}

double numberOf(const nlohmann::json& j, const char* key) {
    return j.is_object() && j.contains(key) && j[key].is_number() ? j[key].get<double>() : 0.0;
}

std::string scalarText(const nlohmann::json& v) {
    if (v.is_string()) return v.get<std::string>();
    if (v.is_boolean()) return v.get<bool>() ? "yes" : "no";
    if (v.is_number_integer() || v.is_number_unsigned()) return v.dump();
    if (v.is_number()) return engine::formatNumber(v.get<double>());
    if (v.is_null()) return "—";
    return v.dump();
}

/// A JSON object as a two-column table; nested objects as nested tables (to `depth`), arrays
/// of a few scalars inline, longer ones by their length.
std::string jsonTable(const nlohmann::json& obj, int depth = 2) {
    std::ostringstream h;
    h << "<table>";
    for (const auto& [key, v] : obj.items()) {
        h << "<tr><th>" << escapeHtml(key) << "</th><td";
        if (v.is_number()) h << " class=\"num\"";
        h << ">";
        if (v.is_object()) {
            h << (depth > 0 ? jsonTable(v, depth - 1) : escapeHtml(v.dump()));
        } else if (v.is_array()) {
            const bool scalars = std::all_of(v.begin(), v.end(), [](const nlohmann::json& e) { return !e.is_structured(); });
            if (scalars && v.size() <= 6) {
                std::string joined;
                for (const auto& e : v) joined += (joined.empty() ? "" : ", ") + scalarText(e);
                h << escapeHtml("(" + joined + ")");
            } else {
                h << v.size() << " entries (report.json)";
            }
        } else {
            h << escapeHtml(scalarText(v));
        }
        h << "</td></tr>";
    }
    h << "</table>";
    return h.str();
}

/// The chosen keys of `obj` (those present), as one table.
nlohmann::json pick(const nlohmann::json& obj, std::initializer_list<const char*> keys) {
    nlohmann::json out = nlohmann::json::object();
    for (const char* k : keys)
        if (obj.contains(k)) out[k] = obj[k];
    return out;
}

/// docs/errors.md's table of warnings: (first cell, what it means, what to do) per row.
struct AdviceRow {
    std::string code, quoted, meaning, todo;
};

std::vector<AdviceRow> adviceRows() {
    std::vector<AdviceRow> rows;
    std::istringstream in(asset(assets::kErrorsMd, assets::kErrorsMdSize));
    std::string line;
    bool inTable = false;
    while (std::getline(in, line)) {
        if (line.rfind("## ", 0) == 0) inTable = line.find("Warnings of") != std::string::npos;
        if (!inTable || line.rfind("| `", 0) != 0) continue;
        std::vector<std::string> cells;
        std::size_t from = 1;
        for (std::size_t bar; (bar = line.find(" | ", from)) != std::string::npos; from = bar + 3)
            cells.push_back(line.substr(from, bar - from));
        cells.push_back(line.substr(from, line.rfind(" |") - from));
        if (cells.size() != 3) continue;
        AdviceRow r;
        const std::string& first = cells[0];
        const std::size_t a = first.find('`'), b = first.find('`', a + 1);
        r.code = first.substr(a + 1, b - a - 1);
        const std::size_t q = first.find('"');
        if (q != std::string::npos) r.quoted = first.substr(q + 1, first.rfind('"') - q - 1);
        r.meaning = cells[1];
        r.todo = cells[2];
        rows.push_back(std::move(r));
    }
    return rows;
}

/// The words of `s` longer than two letters (for matching a message to a quoted phrase).
std::set<std::string> words(const std::string& s) {
    std::set<std::string> out;
    std::string w;
    for (const char c : s + " ") {
        if (std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_') {
            w += char(std::tolower(static_cast<unsigned char>(c)));
        } else {
            if (w.size() > 2) out.insert(w);
            w.clear();
        }
    }
    return out;
}

}  // namespace

namespace {

const std::vector<AdviceRow>& documentedAdvice() {
    static const std::vector<AdviceRow> rows = adviceRows();
    return rows;
}

/// The index in documentedAdvice() of the row for a warning, or -1.
int adviceRow(const std::string& code, const std::string& message) {
    const auto& rows = documentedAdvice();
    const std::set<std::string> said = words(message);
    int best = -1;
    double bestScore = -1.0;
    for (std::size_t i = 0; i < rows.size(); ++i) {
        const auto& r = rows[i];
        if (r.code != code) continue;
        const std::set<std::string> quoted = words(r.quoted);
        std::size_t shared = 0;
        for (const auto& w : quoted) shared += said.count(w);
        const double score = quoted.empty() ? 0.0 : double(shared) / double(quoted.size());
        if (score > bestScore) {
            bestScore = score;
            best = int(i);
        }
    }
    return best;
}

std::string adviceAnchor(int row) { return "errors-" + std::to_string(row); }

}  // namespace

std::pair<std::string, std::string> warningAdvice(const std::string& code, const std::string& message) {
    const int row = adviceRow(code, message);
    if (row < 0) return {};
    const AdviceRow& r = documentedAdvice()[std::size_t(row)];
    return {r.meaning, r.todo};
}

PageMesh pageMesh(const std::string& name, const std::string& label, const engine::Mesh& mesh,
                  std::size_t maxTriangles, double cellMm, const engine::Vec3f& colour, float opacity) {
    PageMesh m;
    m.name = name;
    m.label = label;
    m.display = engine::displayMesh(mesh, maxTriangles, cellMm);
    m.colour = colour;
    m.opacity = opacity;
    return m;
}

namespace {

std::string warningsSection(const nlohmann::json& report) {
    std::ostringstream h;
    h << "<section id=\"warnings\"><h2>Warnings</h2>";
    const nlohmann::json warnings =
        report.contains("warnings") && report["warnings"].is_array() ? report["warnings"] : nlohmann::json::array();
    if (warnings.empty()) h << "<p class=\"ok\">No warnings: every check of this run passed.</p>";
    for (const auto& w : warnings) {
        const std::string code = textOf(w, "code", "?"), message = textOf(w, "message", w.is_object() ? "" : w.dump());
        const int row = adviceRow(code, message);
        h << "<div class=\"warning\" data-code=\"" << escapeHtml(code) << "\"><div><span class=\"code\">"
          << escapeHtml(code) << "</span>: " << escapeHtml(message) << "</div>";
        if (row >= 0) {
            const AdviceRow& r = documentedAdvice()[std::size_t(row)];
            h << "<div class=\"todo\"><b>What it means:</b> " << inlineMarkdown(r.meaning)
              << "</div><div class=\"todo\"><b>What to do:</b> " << inlineMarkdown(r.todo) << "</div>"
              << "<div class=\"note\"><a href=\"#" << adviceAnchor(row)
              << "\">its entry in docs/errors.md</a> (below, with every warning)</div>";
        }
        h << "</div>";
    }
    h << "</section>";
    return h.str();
}

/// docs/errors.md's table of warnings, each row with an anchor the warnings above link to.
std::string warningsReference() {
    std::ostringstream h;
    h << "<section id=\"errors\"><h2>Every warning (docs/errors.md)</h2><table><tr><th>warning</th><th>what it means</th><th>what to do</th></tr>";
    const auto& rows = documentedAdvice();
    for (std::size_t i = 0; i < rows.size(); ++i)
        h << "<tr id=\"" << adviceAnchor(int(i)) << "\"><td><code>" << escapeHtml(rows[i].code) << "</code>"
          << (rows[i].quoted.empty() ? "" : " “" + escapeHtml(rows[i].quoted) + "”") << "</td><td>"
          << inlineMarkdown(rows[i].meaning) << "</td><td>" << inlineMarkdown(rows[i].todo) << "</td></tr>";
    h << "</table></section>";
    return h.str();
}

std::string viewerSection(const PageContent& c) {
    std::ostringstream h;
    h << "<section id=\"view\"><h2>3D view</h2>"
      << "<p class=\"note\">Drag to turn, scroll to zoom, right-drag to move; LPS mm (the patient's Left, "
         "Posterior, Superior are the axes' positive directions, shown in the corner).</p>"
      << "<div class=\"toggles\">";
    std::set<std::string> seen;
    const auto toggle = [&](const std::string& name, const std::string& label, const engine::Vec3f& colour, bool shown) {
        if (!seen.insert(name).second) return;
        h << "<label><input type=\"checkbox\" data-object=\"" << escapeHtml(name) << "\"" << (shown ? " checked" : "")
          << "><span class=\"swatch\" style=\"background:" << hexColour(colour) << "\"></span>" << escapeHtml(label)
          << "</label>";
    };
    for (const auto& m : c.meshes) toggle(m.name, m.label, m.colour, m.shown);
    if (!c.planes.empty()) toggle("planes", "cutting planes", c.planes.front().colour, true);
    if (!c.markers.empty()) toggle("picks", "picks (given and snapped)", c.markers.front().colour, true);
    h << "<button id=\"ctfix-home\" type=\"button\">reset view</button></div>"
      << "<div class=\"viewer\"><canvas id=\"ctfix-viewer\"></canvas>"
      << "<div id=\"ctfix-scale\"><span class=\"bar\"></span><span class=\"label\"></span></div>"
      << "<canvas id=\"ctfix-axes\" width=\"96\" height=\"96\"></canvas></div>"
      << "<p class=\"note\" id=\"ctfix-viewer-note\">";
    for (const auto& m : c.meshes) {
        h << escapeHtml(m.label) << ": " << m.display.mesh.triangles.size() << " triangles";
        if (m.display.cellMm > 0.0)
            h << " shown of " << m.display.sourceTriangles << " (vertex clustering on a "
              << engine::formatNumber(m.display.cellMm) << " mm grid, for display only)";
        h << ". ";
    }
    h << "</p></section>";
    return h.str();
}

/// The data the viewer draws, as JSON (with '<' escaped, so it cannot end the script element).
std::string viewerData(const PageContent& c) {
    nlohmann::json d;
    d["viewer"] = c.viewer;
    d["meshes"] = nlohmann::json::array();
    engine::Mesh framed;  // the points the view opens on
    for (const auto& m : c.meshes) {
        const auto& mesh = m.display.mesh;
        d["meshes"].push_back({{"name", m.name},
                               {"colour", {m.colour[0], m.colour[1], m.colour[2]}},
                               {"opacity", m.opacity},
                               {"onTop", m.onTop},
                               {"positions", base64(mesh.points.data(), mesh.points.size() * sizeof(mesh.points[0]))},
                               {"indices", base64(mesh.triangles.data(), mesh.triangles.size() * sizeof(mesh.triangles[0]))}});
        if (m.framed) {
            const auto base = std::uint32_t(framed.points.size());
            framed.points.insert(framed.points.end(), mesh.points.begin(), mesh.points.end());
            for (const auto& t : mesh.triangles) framed.triangles.emplace_back(t[0] + base, t[1] + base, t[2] + base);
        }
    }
    d["planes"] = nlohmann::json::array();
    for (const auto& p : c.planes)
        d["planes"].push_back({{"point", {p.point[0], p.point[1], p.point[2]}},
                               {"normal", {p.normal[0], p.normal[1], p.normal[2]}},
                               {"size", p.size},
                               {"colour", {p.colour[0], p.colour[1], p.colour[2]}}});
    d["markers"] = nlohmann::json::array();
    for (const auto& k : c.markers)
        d["markers"].push_back({{"point", {k.point[0], k.point[1], k.point[2]}},
                                {"radius", k.radius},
                                {"colour", {k.colour[0], k.colour[1], k.colour[2]}}});
    // The opening view: R facing the viewer (the same rule as the preview pictures), framed.
    const engine::RenderParams view = c.view ? *c.view : engine::viewFacing(framed);
    engine::Vec3d lo(std::numeric_limits<double>::max()), hi(-std::numeric_limits<double>::max());
    for (const auto& p : framed.points)
        for (int a = 0; a < 3; ++a) {
            lo[a] = std::min(lo[a], double(p[a]));
            hi[a] = std::max(hi[a], double(p[a]));
        }
    const bool any = !framed.points.empty();
    const engine::Vec3d centre = any ? (lo + hi) * 0.5 : engine::Vec3d(0.0);
    const double half = any ? 0.6 * (hi - lo).length() : 50.0;
    d["view"] = {{"direction", {view.viewDirection[0], view.viewDirection[1], view.viewDirection[2]}},
                 {"up", {view.up[0], view.up[1], view.up[2]}},
                 {"centre", {centre[0], centre[1], centre[2]}},
                 {"halfHeight", std::max(half, 1.0)}};
    std::string text = d.dump();
    std::string safe;
    safe.reserve(text.size());
    for (const char ch : text) safe += ch == '<' ? std::string("\\u003c") : std::string(1, ch);
    return safe;
}

/// The fixture's part of the report (`fixture` and `run`), or null.
const nlohmann::json* fixtureReport(const nlohmann::json& report) {
    return report.contains("fixture") && report["fixture"].is_object() ? &report["fixture"] : nullptr;
}

std::string qualitySection(const nlohmann::json& report) {
    std::ostringstream h;
    h << "<section id=\"quality\"><h2>Quality</h2>";
    if (report.contains("outer_surface")) {
        const auto& r = report["outer_surface"];
        h << "<h3>The outer surface R</h3>"
          << jsonTable(pick(r, {"triangles", "vertices", "area_mm2", "components", "boundary_loops", "non_manifold_edges",
                                "non_manifold_vertices", "misoriented_edges", "degenerate_triangles", "self_intersections",
                                "plane_holes_closed", "boundary_off_plane_mm", "size"}));
    }
    if (report.contains("level_set"))
        h << "<h3>The level set</h3>"
          << jsonTable(pick(report["level_set"], {"converged", "iterations", "front_size", "bone_width_mm",
                                                  "eroded_region_fraction", "engine"}));
    if (report.contains("bone_sections"))
        h << "<h3>The bone between the planes</h3>" << jsonTable(report["bone_sections"], 1);
    if (const nlohmann::json* f = fixtureReport(report))
        h << "<h3>The fixture</h3>"
          << jsonTable(pick(*f, {"failed", "volume_mm3", "contact_area_mm2", "fit", "thickness", "gap_to_r_mm", "quality",
                                 "surface_size"}));
    h << "</section>";
    return h.str();
}

std::string picturesSection(const PageContent& c) {
    if (c.pictures.empty()) return "";
    std::ostringstream h;
    h << "<section id=\"pictures\"><h2>Pictures</h2><p class=\"note\">Also in preview/ beside this page; "
         "open a picture in a tab of its own for its full size.</p><div class=\"pictures\">";
    for (const auto& p : c.pictures)
        h << "<figure><img alt=\"" << escapeHtml(p.file) << "\" src=\"data:image/png;base64," << base64(p.png.data(), p.png.size())
          << "\"><figcaption><code>" << escapeHtml(p.file) << "</code>: " << escapeHtml(p.caption) << "</figcaption></figure>";
    h << "</div></section>";
    return h.str();
}

std::string parametersSection(const nlohmann::json& report) {
    std::ostringstream h;
    h << "<section id=\"parameters\"><h2>Inputs and parameters</h2>";
    if (const std::string line = textOf(report, "command_line"); !line.empty())
        h << "<p><code>" << escapeHtml(line) << "</code></p>";
    if (report.contains("inputs")) h << "<h3>Inputs</h3>" << jsonTable(report["inputs"]);
    if (report.contains("cut"))
        h << "<h3>Cutting (§3)</h3>" << jsonTable(pick(report["cut"], {"plane_search", "search_radius_mm", "hole_diameter_mm", "picks", "planes", "counts"}), 2);
    if (report.contains("level_set") && report["level_set"].contains("parameters"))
        h << "<h3>Level set (§4)</h3>" << jsonTable(report["level_set"]["parameters"]);
    if (report.contains("hole_filling")) h << "<h3>Hole filling (§5)</h3>" << jsonTable(report["hole_filling"]);
    if (const nlohmann::json* f = fixtureReport(report))
        for (const char* k : {"surface", "plate", "placement", "pose_source", "parameters", "print"})
            if (f->contains(k)) h << "<h3>Fixture: " << k << "</h3>" << ((*f)[k].is_object() ? jsonTable((*f)[k], 1) : escapeHtml(scalarText((*f)[k])));
    h << "</section>";
    return h.str();
}

std::string timingsSection(const nlohmann::json& report) {
    std::ostringstream h;
    h << "<section id=\"timings\"><h2>Run time and memory</h2><table><tr><th>stage</th><th>seconds</th><th>peak memory (MiB)</th></tr>";
    double total = 0.0;
    const nlohmann::json stages =
        report.contains("stages") && report["stages"].is_array() ? report["stages"] : nlohmann::json::array();
    for (const auto& s : stages) {
        const double sec = numberOf(s, "seconds");
        total += sec;
        char mib[32];
        std::snprintf(mib, sizeof mib, "%.0f", numberOf(s, "peak_rss_bytes") / (1024.0 * 1024.0));
        char secs[32];
        std::snprintf(secs, sizeof secs, "%.3f", sec);
        h << "<tr><td>" << escapeHtml(textOf(s, "stage")) << "</td><td class=\"num\">" << secs
          << "</td><td class=\"num\">" << mib << "</td></tr>";
    }
    char secs[32];
    std::snprintf(secs, sizeof secs, "%.3f", total);
    h << "<tr><th>total</th><td class=\"num\"><b>" << secs << "</b></td><td></td></tr></table>";
    if (report.contains("runtime")) h << jsonTable(report["runtime"]);
    h << "</section>";
    return h.str();
}

}  // namespace

std::string reportPageHtml(const nlohmann::json& report, const PageContent& content) {
    const std::string command = textOf(report, "command", "extract");
    std::string input = report.contains("inputs") ? textOf(report["inputs"], "ct") : std::string();
    if (const nlohmann::json* f = fixtureReport(report); input.empty() && f && f->contains("surface") && (*f)["surface"].is_object())
        for (const char* k : {"file", "from", "source"})
            if ((*f)["surface"].contains(k) && (*f)["surface"][k].is_string()) {
                input = (*f)["surface"][k].get<std::string>();
                break;
            }
    std::ostringstream h;
    h << "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
      // Nothing may be fetched: scripts, styles and pictures are all in this file.
      << "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; img-src data:; "
         "style-src 'unsafe-inline'; script-src 'unsafe-inline'\">"
      << "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
      << "<meta name=\"generator\" content=\"ctfix " << kCtfixVersion << "\">"
      << "<title>ctfix " << escapeHtml(command) << (input.empty() ? "" : " — " + escapeHtml(input)) << "</title><style>"
      << asset(assets::kPageCss, assets::kPageCssSize) << "</style></head><body>"
      << "<header><h1>ctfix " << escapeHtml(command) << " report</h1><p>"
      << (input.empty() ? "" : "input " + escapeHtml(input) + " · ") << "ctfix " << kCtfixVersion << " · "
      << reportDate() << " · every number is in report.json beside this page</p></header><main>";
    h << warningsSection(report);
    if (content.viewer) h << viewerSection(content);
    h << qualitySection(report) << (content.viewer ? picturesSection(content) : "") << parametersSection(report)
      << timingsSection(report) << warningsReference() << "</main>";
    if (content.viewer)
        h << "<script>" << asset(assets::kThreeJs, assets::kThreeJsSize) << "</script><script>"
          << asset(assets::kOrbitControlsJs, assets::kOrbitControlsJsSize) << "</script>"
          << "<script type=\"application/json\" id=\"ctfix-data\">" << viewerData(content) << "</script><script>"
          << asset(assets::kViewerJs, assets::kViewerJsSize) << "</script>";
    h << "</body></html>\n";
    return h.str();
}

void writeReportPage(const std::string& path, const nlohmann::json& report, const PageContent& content) {
    const std::string html = reportPageHtml(report, content);
    std::ofstream out(path, std::ios::binary);
    if (!out) throw engine::IoError(path, "cannot open for writing");
    out.write(html.data(), std::streamsize(html.size()));
    out.close();
    if (!out) throw engine::IoError(path, "write failed");
}

}  // namespace tools
