// SPDX-License-Identifier: Apache-2.0
// report.html as a document: self-contained, its data what it was given, warnings with the
// advice docs/errors.md gives for them.
#include "tools/common/report_page.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cstring>
#include <fstream>
#include <sstream>
#include <string>

namespace {

std::vector<unsigned char> fromBase64(const std::string& s) {
    std::vector<unsigned char> out;
    unsigned v = 0;
    int bits = 0;
    for (const char c : s) {
        const char* table = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
        const char* at = std::strchr(table, c);
        if (c == '=' || !at) break;
        v = (v << 6) | unsigned(at - table);
        bits += 6;
        if (bits >= 8) {
            bits -= 8;
            out.push_back((unsigned char)((v >> bits) & 0xff));
        }
    }
    return out;
}

std::string between(const std::string& s, const std::string& open, const std::string& close) {
    const std::size_t a = s.find(open);
    if (a == std::string::npos) return {};
    const std::size_t b = s.find(close, a + open.size());
    return s.substr(a + open.size(), b - a - open.size());
}

/// docs/errors.md's warning rows as (code, the quoted words of the first cell, the advice).
std::vector<std::array<std::string, 3>> documentedRows() {
    std::ifstream in(std::string(CTFIX_SOURCE_DIR) + "/docs/errors.md");
    std::vector<std::array<std::string, 3>> rows;
    std::string line;
    bool table = false;
    while (std::getline(in, line)) {
        if (line.rfind("## ", 0) == 0) table = line.find("Warnings of") != std::string::npos;
        if (!table || line.rfind("| `", 0) != 0) continue;
        const std::size_t a = line.find('`'), b = line.find('`', a + 1);
        const std::size_t q0 = line.find('"'), cellEnd = line.find(" | ");
        std::string quoted;
        if (q0 != std::string::npos && q0 < cellEnd) quoted = line.substr(q0 + 1, line.rfind('"', cellEnd) - q0 - 1);
        const std::size_t last = line.rfind(" | ");
        rows.push_back({line.substr(a + 1, b - a - 1), quoted, line.substr(last + 3, line.rfind(" |") - last - 3)});
    }
    return rows;
}

}  // namespace

// Every warning row of docs/errors.md is what the page gives for a message with its words; a
// code with several rows gets the row its message matches, not the first.
TEST(ReportPage, EachWarningGetsTheAdviceDocumentedForIt) {
    const auto rows = documentedRows();
    ASSERT_GE(rows.size(), 12u);
    std::size_t multi = 0;
    for (const auto& r : rows) {
        const auto [meaning, todo] = tools::warningAdvice(r[0], "ctfix: " + r[1] + " (at 12.5 mm)");
        EXPECT_FALSE(meaning.empty()) << r[0];
        EXPECT_EQ(todo, r[2]) << r[0] << ": " << r[1];
        multi += !r[1].empty();
    }
    EXPECT_GE(multi, 5u) << "front_leak and bone_eroded have several rows each";
    EXPECT_TRUE(tools::warningAdvice("no_such_code", "x").first.empty());
}

// The page holds everything it shows: the viewer's data decodes to the meshes given; the
// warnings are there in words with their advice; nothing is fetched from elsewhere.
TEST(ReportPage, IsSelfContainedAndCarriesTheMeshesAndWarnings) {
    engine::Mesh tri;
    tri.points = {engine::Vec3f(1.0f, 2.0f, 3.0f), engine::Vec3f(4.0f, 5.0f, 6.5f), engine::Vec3f(-1.0f, 0.25f, 9.0f)};
    tri.triangles = {openvdb::Vec3I(0, 1, 2)};
    tools::PageContent c;
    c.meshes.push_back(tools::pageMesh("R", "outer surface R", tri, 100, 0.5, {0.94f, 0.55f, 0.08f}));
    c.meshes.back().framed = true;
    c.planes.push_back({"start plane", engine::Vec3d(0, 0, 1), engine::Vec3d(0, 0, 1), 30.0, {0.2f, 0.75f, 0.3f}});
    c.pictures.push_back({"preview/x.png", "a picture", {0x89, 'P', 'N', 'G'}});
    nlohmann::json report = {{"command", "extract"},
                             {"command_line", "ctfix extract --ct </script>.nii"},
                             {"inputs", {{"ct", "a<b>.nii"}}},
                             {"warnings", {{{"code", "iteration_cap"}, {"message", "the level set did not stop"}}}},
                             {"stages", {{{"stage", "load"}, {"seconds", 0.5}, {"peak_rss_bytes", 1048576}}}}};
    const std::string html = tools::reportPageHtml(report, c);
    const nlohmann::json data = nlohmann::json::parse(between(html, "id=\"ctfix-data\">", "</script>"));
    ASSERT_EQ(data["meshes"].size(), 1u);
    const auto pos = fromBase64(data["meshes"][0]["positions"].get<std::string>());
    ASSERT_EQ(pos.size(), 9 * sizeof(float));
    EXPECT_EQ(std::memcmp(pos.data(), tri.points.data(), pos.size()), 0);
    const auto idx = fromBase64(data["meshes"][0]["indices"].get<std::string>());
    ASSERT_EQ(idx.size(), 3 * sizeof(std::uint32_t));
    EXPECT_EQ(data["planes"][0]["size"], 30.0);
    EXPECT_NE(html.find("data-object=\"R\""), std::string::npos);
    EXPECT_NE(html.find("data-object=\"planes\""), std::string::npos);
    // User text is escaped: it can end neither the script element nor a tag.
    EXPECT_EQ(html.find("</script>.nii"), std::string::npos);
    EXPECT_EQ(html.find("a<b>"), std::string::npos);
    EXPECT_NE(html.find("a&lt;b&gt;.nii"), std::string::npos);
    // The warning, its advice, the timings.
    EXPECT_NE(html.find("the level set did not stop"), std::string::npos);
    {
        // The advice as words: the warning's block with its tags removed holds it.
        const std::string block = between(html, "data-code=\"iteration_cap\">", "docs/errors.md");
        std::string text, advice;
        bool tag = false;
        for (const char ch : block) {
            if (ch == '<') tag = true;
            else if (ch == '>') tag = false;
            else if (!tag) text += ch;
        }
        for (const char ch : tools::warningAdvice("iteration_cap", "").second)
            if (ch != '`') advice += ch;
        EXPECT_NE(text.find("What to do: " + advice), std::string::npos) << text;
        // Its link leads to the row of the reference table on the same page.
        const std::string target = between(block, "href=\"#", "\"");
        ASSERT_FALSE(target.empty());
        const std::string row = between(html, "<tr id=\"" + target + "\">", "</tr>");
        EXPECT_NE(row.find("<code>iteration_cap</code>"), std::string::npos) << row;
    }
    EXPECT_NE(html.find("<td>load</td>"), std::string::npos);
    EXPECT_NE(html.find("src=\"data:image/png;base64,iVBORw"), std::string::npos);
    for (const char* ref : {"src=\"http", "href=\"http", "src=\"//", "<link ", "@import"})
        EXPECT_EQ(html.find(ref), std::string::npos) << ref;
    EXPECT_NE(html.find("default-src 'none'"), std::string::npos);
    // Text only: no viewer, no script.
    c.viewer = false;
    const std::string words = tools::reportPageHtml(report, c);
    EXPECT_EQ(words.find("<script"), std::string::npos);
    EXPECT_NE(words.find("the level set did not stop"), std::string::npos);
}

// A report.json with unexpected values (a hand-edited or older one) still gives a page: the
// page shows what is there and never fails the run that writes it.
TEST(ReportPage, UnexpectedReportValuesStillGiveAPage) {
    const nlohmann::json odd = {{"command", 7},
                                {"command_line", {1, 2}},
                                {"inputs", "not an object"},
                                {"warnings", {"a bare string", 3, {{"code", 5}, {"message", nullptr}}}},
                                {"stages", {"load", {{"stage", 1}, {"seconds", "fast"}}}},
                                {"level_set", 4},
                                {"fixture", {{"fit", "n/a"}}}};
    std::string html;
    EXPECT_NO_THROW(html = tools::reportPageHtml(odd, tools::PageContent{}));
    EXPECT_NE(html.find("a bare string"), std::string::npos);
    EXPECT_NE(html.find("id=\"timings\""), std::string::npos);
}
