// SPDX-License-Identifier: Apache-2.0
#include "engine/io/vdb_io.h"

#include "engine/core/allocation_cap.h"
#include "engine/core/atomic_output.h"
#include "engine/core/errors.h"

#include <openvdb/io/File.h>
#include <openvdb/io/Stream.h>
#include <tbb/task_arena.h>

#include <signal.h>
#include <sys/wait.h>
#include <fcntl.h>
#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <chrono>
#include <algorithm>
#include <cstring>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <ios>
#include <iterator>
#include <stdexcept>
#include <vector>

namespace engine {

namespace {
/// OpenVDB stamps every file with a random UUID (36 ASCII characters in the header). Replace it
/// with one derived from the rest of the file, so equal grids give byte-identical files.
void makeUuidDeterministic(const std::string& path) {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    std::string head(128, '\0');
    f.read(&head[0], std::streamsize(head.size()));
    head.resize(std::size_t(f.gcount()));
    const auto isUuid = [&](std::size_t at) {
        if (at + 36 > head.size()) return false;
        for (std::size_t i = 0; i < 36; ++i) {
            const char c = head[at + i];
            const bool dash = i == 8 || i == 13 || i == 18 || i == 23;
            if (dash ? c != '-' : !std::isxdigit(static_cast<unsigned char>(c))) return false;
        }
        return true;
    };
    std::size_t at = 0;
    while (at + 36 <= head.size() && !isUuid(at)) ++at;
    if (at + 36 > head.size()) return;  // not found: leave the file as OpenVDB wrote it
    // The file read back in 1 MB pieces (one reused buffer: a fresh 16 MB buffer cost ~4 000 page
    // faults, ~50 ms on a virtual machine), its UUID zeroed, hashed 8 bytes at a time (two 64-bit
    // lanes; the pieces are multiples of 8 bytes, so the words are those of the whole file).
    f.clear();
    f.seekg(0, std::ios::end);
    const std::streamoff end = f.tellg();
    if (end < std::streamoff(at + 36)) return;  // cannot tell its size: leave it as written
    const auto size = std::size_t(end);
    std::uint64_t h1 = 0xcbf29ce484222325ull ^ size, h2 = 0x9e3779b97f4a7c15ull;
    const auto mix = [&](std::uint64_t w) {
        h1 = (h1 ^ w) * 0x100000001b3ull;
        h1 ^= h1 >> 29;
        h2 = (h2 ^ w) * 0xff51afd7ed558ccdull + 0x632be59bd9b4e019ull;
        h2 ^= h2 >> 32;
    };
    constexpr std::size_t kPiece = std::size_t(1) << 20;
    std::vector<char> piece(std::min(kPiece, size));  // no more than the file
    f.seekg(0);
    for (std::size_t pos = 0; pos < size;) {
        const std::size_t n = std::min(kPiece, size - pos);
        f.read(piece.data(), std::streamsize(n));
        if (std::size_t(f.gcount()) != n) return;  // could not read it back: leave it as written
        for (std::size_t j = std::max(pos, at); j < std::min(pos + n, at + 36); ++j) piece[j - pos] = '\0';
        std::size_t i = 0;
        for (; i + 8 <= n; i += 8) {  // little-endian words on any host: the same UUID everywhere
            const auto* b = reinterpret_cast<const unsigned char*>(piece.data() + i);
            mix(std::uint64_t(b[0]) | std::uint64_t(b[1]) << 8 | std::uint64_t(b[2]) << 16 | std::uint64_t(b[3]) << 24 |
                std::uint64_t(b[4]) << 32 | std::uint64_t(b[5]) << 40 | std::uint64_t(b[6]) << 48 | std::uint64_t(b[7]) << 56);
        }
        for (; i < n; ++i) mix(static_cast<unsigned char>(piece[i]));  // the file's last bytes
        pos += n;
    }
    char uuid[40];
    std::snprintf(uuid, sizeof uuid, "%08x-%04x-5%03x-%04x-%012llx", unsigned(h1 >> 32), unsigned((h1 >> 16) & 0xffff),
                  unsigned(h1 & 0xfff), unsigned(0x8000 | (h2 >> 50)), (unsigned long long)(h2 & 0xffffffffffffull));
    f.clear();
    f.seekp(std::streamoff(at));
    f.write(uuid, 36);
}
}  // namespace

void writeVdb(const std::string& path, const openvdb::GridCPtrVec& grids, bool overwrite,
              const openvdb::MetaMap& fileMeta) {
    StagedOutput staged(path, StagedOutput::Kind::File, overwrite);
    try {
        openvdb::io::File file(staged.tempPath());
        unsigned compression = openvdb::io::COMPRESS_ACTIVE_MASK;
        if (openvdb::io::Archive::hasBloscCompression())
            compression |= openvdb::io::COMPRESS_BLOSC;
        else
            compression |= openvdb::io::COMPRESS_ZIP;
        file.setCompression(compression);
        file.write(grids, fileMeta);
        file.close();
        makeUuidDeterministic(staged.tempPath());
    } catch (const openvdb::Exception& e) {
        throw IoError(path, std::string("cannot write .vdb: ") + e.what());
    }
    staged.commit();
}

// Present only in sanitizer builds (weak: null otherwise).
extern "C" void __sanitizer_set_death_callback(void (*callback)(void)) __attribute__((weak));

namespace {
std::string describeStatus(int status) {
    if (WIFSIGNALED(status)) {
        const char* name = ::strsignal(WTERMSIG(status));
        return "signal " + std::to_string(WTERMSIG(status)) + (name ? std::string(", ") + name : std::string());
    }
    return "exit code " + std::to_string(WEXITSTATUS(status));
}

/// OpenVDB's readers are not memory-safe on damaged files: fuzz_vdb found a heap overflow in its
/// `bloscFromStream`, which copies as many bytes as a block's length field says before checking
/// it against the buffer. So the file is read once in a child process (fork, no exec) first. If
/// OpenVDB crashes there, this process is untouched and the file is refused; if the child reads
/// it, the real read follows here. If the child's read throws, its error (`read` throws only
/// IoError or InvalidInput) comes back through a pipe and is thrown here, without reading the
/// file in this process: a damage that overflows a buffer before the reader notices and throws
/// would otherwise corrupt this process's heap (it did, found by running the fuzz corpus after
/// other tests in one process). The child runs under the same AllocationCap (it is a copy of
/// this thread) and in a one-thread TBB arena (a forked child has no TBB workers).
void readInChildFirst(const std::string& path, const std::string& what, std::size_t bytes,
                      const std::function<void()>& read) {
    std::fflush(nullptr);
    int fds[2] = {-1, -1};
    const bool piped = ::pipe2(fds, O_CLOEXEC) == 0;  // (not inherited across an exec elsewhere)
    const pid_t pid = ::fork();
    if (pid < 0) {  // no child to be had: read in this process only
        if (piped) {
            ::close(fds[0]);
            ::close(fds[1]);
        }
        return;
    }
    if (pid == 0) {
        // A crash here must end this child only: no inherited crash handlers (libFuzzer's would
        // record the parent's input as a crash; ctfix's abort guard would report for the parent).
        for (const int sig : {SIGSEGV, SIGBUS, SIGABRT, SIGILL, SIGFPE}) ::signal(sig, SIG_DFL);
        if (&__sanitizer_set_death_callback) __sanitizer_set_death_callback(nullptr);
        int code = 0;
        std::string message;  // kind ('I' IoError, 'V' InvalidInput, '?' other), then the text
        try {
            tbb::task_arena one(1);
            one.execute(read);
        } catch (const IoError& e) {
            code = 3;
            message = std::string("I") + e.what();
        } catch (const InvalidInput& e) {
            code = 3;
            message = std::string("V") + e.what();
        } catch (const std::bad_alloc&) {  // out of memory (not a damaged size: that is an IoError)
            code = 3;
            message = "M";
        } catch (...) {
            code = 3;
            message = "?";
        }
        if (piped) {
            ::close(fds[0]);
            message.resize(std::min<std::size_t>(message.size(), 4000));  // fits the pipe: never blocks
            if (!message.empty() && ::write(fds[1], message.data(), message.size()) < 0) code = 4;
            ::close(fds[1]);
        }
        std::_Exit(code);  // no destructors, atexit handlers or stdio flushes of the parent's state
    }
    if (piped) ::close(fds[1]);
    std::string message;  // what the child sent (after it exited: at most 4000 bytes, buffered)
    // Called once the child is gone: all it wrote is in the pipe, so the read end is drained
    // without blocking (another process that inherited the write end could otherwise hold the
    // read open) and closed.
    const auto collect = [&] {
        if (!piped) return;
        ::fcntl(fds[0], F_SETFL, ::fcntl(fds[0], F_GETFL) | O_NONBLOCK);
        char buf[4096];
        for (;;) {
            const ssize_t n = ::read(fds[0], buf, sizeof buf);
            if (n > 0) {
                message.append(buf, std::size_t(n));
            } else if (n < 0 && errno == EINTR) {
                continue;
            } else {
                break;
            }
        }
        ::close(fds[0]);
    };
    const auto limit = std::chrono::seconds(60 + std::int64_t(bytes >> 22));  // + 1 s per 4 MiB
    const auto deadline = std::chrono::steady_clock::now() + limit;
    int status = 0;
    for (;;) {
        const pid_t r = ::waitpid(pid, &status, WNOHANG);
        if (r == pid) break;
        if (r < 0 && errno != EINTR) {  // the child cannot be waited for (reaped elsewhere?)
            if (piped) ::close(fds[0]);
            return;  // read in this process only, as when there is no child
        }
        if (std::chrono::steady_clock::now() > deadline) {
            ::kill(pid, SIGKILL);
            ::waitpid(pid, &status, 0);
            collect();
            throw IoError(path, what + ": reading it did not finish within " + std::to_string(limit.count()) +
                                    " s (a damaged file?)");
        }
        ::usleep(1000);
    }
    collect();
    if (WIFEXITED(status) && WEXITSTATUS(status) == 0) return;
    if (WIFEXITED(status) && WEXITSTATUS(status) == 3) {
        const std::string prefix = path + ": ";
        if (!message.empty() && message[0] == 'I') {
            std::string text = message.substr(1);
            if (text.compare(0, prefix.size(), prefix) == 0) text.erase(0, prefix.size());
            throw IoError(path, text);
        }
        if (!message.empty() && message[0] == 'V') throw InvalidInput(message.substr(1));
        if (!message.empty() && message[0] == 'M') throw std::bad_alloc();
        if (piped || !message.empty())  // ('?', or a lost message: still a failed read)
            throw IoError(path, what + ": damaged file (reading it failed in a child process)");
        return;  // no pipe, so no word from the child: read here, which reports the error
    }
    throw IoError(path, what + ": damaged file: OpenVDB's reader crashed on it in a child process (" +
                            describeStatus(status) + "), so it is not read here");
}
}  // namespace

void guardedVdbRead(const std::string& path, const std::string& what, const std::function<void()>& read) {
    std::error_code ec;
    const std::uintmax_t size = std::filesystem::file_size(path, ec);
    const std::size_t bytes = ec ? 0 : std::size_t(size);
    AllocationCap cap = AllocationCap::forFileOfSize(bytes);
    // The read, its failures as IoError (the same in the child of readInChildFirst and here).
    const auto translated = [&] {
        try {
            read();
        } catch (const IoError&) {
            throw;
        } catch (const InvalidInput&) {
            throw;
        } catch (const openvdb::Exception& e) {
            throw IoError(path, what + ": " + e.what());
        } catch (const std::length_error&) {
            // e.g. a negative grid count handed to vector::reserve (found by fuzz_vdb).
            throw IoError(path, what + ": damaged file: a count or length is out of range");
        } catch (const std::ios_base::failure&) {
            throw IoError(path, what + ": the data ends before what the file describes (truncated, or a damaged count)");
        } catch (const std::bad_alloc&) {
            if (!cap.tripped()) throw;
            // A damaged size field (a string length, a compressed block size, a node count; found by
            // fuzz_vdb): the file asks for far more than its own size can fill.
            throw IoError(path, what + ": damaged file: it asks for " +
                                    formatNumber(double(cap.refusedRequest()) / double(1 << 20)) +
                                    " MiB at once, more than a .vdb of " + std::to_string(bytes) + " bytes can need");
        }
    };
    readInChildFirst(path, what, bytes, translated);
    translated();
}

openvdb::GridPtrVec readVdb(const std::string& path) {
    openvdb::GridPtrVec grids;
    guardedVdbRead(path, "not a readable .vdb file", [&] {
        // Read as a stream that throws at the first read past its end: OpenVDB's readers do
        // not check every read, and a damaged count (e.g. of a root node's tiles) made them
        // loop billions of times over an exhausted stream (found by fuzz_vdb: a hang).
        std::ifstream in(path, std::ios::binary);
        if (!in) throw IoError(path, "cannot open the file");
        in.exceptions(std::ios::failbit | std::ios::badbit);
        openvdb::io::Stream stream(in, /*delayLoad=*/false);
        if (auto all = stream.getGrids()) grids = *all;
    });
    return grids;
}

}  // namespace engine
