// SPDX-License-Identifier: Apache-2.0
// ctfix view: the stage grids of an extract (or run) folder in OpenVDB's viewer. vdb_view reads a
// VDB from its standard input whenever that is not a terminal (and then ignores a file named on
// its command line), so it is started with the file as its standard input: `vdb_view < FILE`
// works from a terminal, a script or a desktop launcher alike.
#include "engine/core/errors.h"
#include "engine/io/vdb_display.h"
#include "engine/io/vdb_io.h"
#include "tools/common/cli_helpers.h"
#include "tools/common/exit_codes.h"
#include "tools/common/output_set.h"
#include "tools/ctfix/commands.h"

#include <openvdb/io/File.h>

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <sstream>

namespace tools {

namespace {
struct ViewOptions {
    std::string path;
    bool print = false;
    std::string masks = "surfaces";
    std::string out;  ///< write the grids as vdb_view gets them, instead of starting it
    bool force = false;
};

bool onPath(const std::string& program) {
    const char* path = std::getenv("PATH");
    std::stringstream dirs(path ? path : "");
    std::string dir;
    while (std::getline(dirs, dir, ':'))
        if (!dir.empty() && ::access((dir + "/" + program).c_str(), X_OK) == 0) return true;
    return false;
}

int runView(const ViewOptions& o) {
    std::string file = o.path;
    if (std::filesystem::is_directory(file)) file += "/stages.vdb";
    if (!std::filesystem::is_regular_file(file))
        throw engine::InvalidInput(o.path + ": no stages.vdb there: give an extract or run output folder (written "
                                            "without --no-stages) or a .vdb file");
    if (!o.out.empty()) {
        // The grids as vdb_view gets them, for other OpenVDB tools (vdb_render draws level sets).
        if (std::filesystem::path(o.out).extension() != ".vdb") throw UsageError("--out " + o.out + ": expected a .vdb file");
        OutputSet outputs(o.force);
        outputs.protectInput(file);
        const std::string target = outputs.add(o.out);
        openvdb::GridPtrVec grids = engine::readVdb(file);
        const std::size_t shown = o.masks == "surfaces" ? engine::masksAsLevelSets(grids) : 0;
        // The file's own metadata (creator, command, input) comes along.
        openvdb::MetaMap fileMeta;
        engine::guardedVdbRead(file, "cannot read the file's metadata", [&] {
            openvdb::io::File in(file);
            in.open(false);
            if (auto m = in.getMetadata()) fileMeta = *m;
            in.close();
        });
        fileMeta.insertMeta("ctfix_shown_as", openvdb::StringMetadata(shown ? "masks as level sets (ctfix view --out)"
                                                                               : "as stored (ctfix view --out)"));
        engine::writeVdb(target, openvdb::GridCPtrVec(grids.begin(), grids.end()), true, fileMeta);
        outputs.commitAll();
        std::cout << "written: " << o.out << " (" << grids.size() << " grids, " << shown << " mask(s) as level sets)\n";
        return kExitOk;
    }
    const std::string command = "vdb_view < " + shellQuote(file);
    if (o.print) {
        std::cout << command << "\n";
        return kExitOk;
    }
    if (!onPath("vdb_view"))
        throw engine::InvalidInput("vdb_view is not installed (Debian: apt-get install libopenvdb-tools); "
                                   "elsewhere, run: " + command);
    int in = -1;
    if (o.masks == "surfaces") {
        // vdb_view draws boolean grids as their leaf boxes: the masks go to it as level sets,
        // in a file of their own that is unlinked as soon as it is open (nothing is left behind).
        openvdb::GridPtrVec grids = engine::readVdb(file);
        const std::size_t shown = engine::masksAsLevelSets(grids);
        const char* tmp = std::getenv("TMPDIR");
        std::string temp = std::string(tmp && *tmp ? tmp : "/tmp") + "/ctfix-view-XXXXXX";
        const int fd = ::mkstemp(temp.data());
        if (fd < 0) throw engine::IoError(temp, "cannot create the temporary file for vdb_view");
        ::close(fd);
        try {
            openvdb::io::File out(temp);
            out.setCompression(openvdb::io::COMPRESS_NONE);  // read once, at once
            openvdb::GridCPtrVec constGrids(grids.begin(), grids.end());
            out.write(constGrids);
            out.close();
        } catch (const std::exception& e) {
            ::unlink(temp.c_str());
            throw engine::IoError(temp, std::string("cannot write the grids for vdb_view: ") + e.what());
        }
        in = ::open(temp.c_str(), O_RDONLY | O_CLOEXEC);
        ::unlink(temp.c_str());
        if (in < 0) throw engine::IoError(temp, "cannot be opened");
        std::cerr << "ctfix view: " << shown << " mask(s) shown as surfaces (--masks boxes: as stored)\n";
    } else {
        in = ::open(file.c_str(), O_RDONLY | O_CLOEXEC);
        if (in < 0) throw engine::IoError(file, "cannot be opened");
    }
    const pid_t child = ::fork();
    if (child < 0) {
        ::close(in);
        throw engine::IoError(file, "cannot start vdb_view (fork failed)");
    }
    if (child == 0) {
        ::dup2(in, STDIN_FILENO);
        char name[] = "vdb_view";
        char* argv[] = {name, nullptr};
        ::execvp(name, argv);
        ::_exit(127);
    }
    ::close(in);
    int status = 0;
    while (::waitpid(child, &status, 0) < 0)
        if (errno != EINTR) throw engine::IoError(file, "lost vdb_view (waitpid failed)");
    if (WIFEXITED(status)) return WEXITSTATUS(status);
    return 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
}
}  // namespace

void addViewCommand(CLI::App& app, GlobalOptions& globals, Runner& runner) {
    auto o = std::make_shared<ViewOptions>();
    auto* sub = app.add_subcommand("view", "Show the stage grids (stages.vdb) in OpenVDB's vdb_view");
    sub->add_option("path", o->path, "An extract or run output folder, or a .vdb file")->required();
    sub->add_flag("--print", o->print, "Print the command that shows the file as stored instead of running anything");
    sub->add_option("--masks", o->masks,
                    "surfaces (default): the boolean stage grids (chi, region, caps, fronts, patches) as level sets, "
                    "which vdb_view draws as surfaces; boxes: as stored (vdb_view draws their leaf boxes)")
        ->check(CLI::IsMember({"surfaces", "boxes"}));
    sub->add_option("--out", o->out, "Write the grids as vdb_view would get them to this .vdb (for vdb_render and other "
                                     "OpenVDB tools) instead of starting vdb_view");
    sub->add_flag("--force", o->force, "Replace an existing --out file");
    addGlobalOptions(*sub, globals);
    sub->callback([o, &runner] { runner = [o] { return runView(*o); }; });
}

}  // namespace tools
