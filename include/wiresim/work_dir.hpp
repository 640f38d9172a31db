// The work directory OUTPUT.d/ of a study (docs/batch.md, "The work directory"): created, or
// taken up again, safely when several processes (shards on one machine, MPI ranks, array tasks
// on a shared file system) do it at the same moment.
#pragma once

#include <string>

namespace wiresim {

/// Makes `dir` the work directory of the study whose text hashes to `hash`.
///
/// study.toml and study.hash are each written to a file with a name of this process's own
/// (host, pid, a counter) and published with link(2), which fails if the name exists: of
/// processes racing to create the directory, exactly one publishes each file, and the others
/// find it complete. (The previous rename of a shared "study.hash.part" let two processes
/// truncate and rename each other's file.)
///
/// Throws std::runtime_error if the directory holds another study's hash, or if it already
/// belonged to this study and `resume` is false. A process that loses the race to publish
/// study.hash of the same study goes on (the directory is as new as the one it meant to make).
/// Returns true if this call published study.hash.
bool prepare_work_directory(const std::string& dir, const std::string& study_text,
                            const std::string& hash, bool resume);

/// A file name unique to this process and call: "PATH.part.HOST.PID.N".
std::string private_part_name(const std::string& path);

/// Removes a work directory (flat: run files and bookkeeping) as std::filesystem::remove_all
/// does, its files unlinked from several threads at once (work_dir.cpp). Whatever is left goes
/// through remove_all, which throws on failure.
void remove_work_directory(const std::string& dir);

}  // namespace wiresim
