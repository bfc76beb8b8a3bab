#pragma once
/// \file basis.h
/// A basis database: n materials giving 3n single-channel basis BRDFs in
/// material-major order (m0.R, m0.G, m0.B, m1.R, …), SPEC §3.
/// Sources: a directory of *.binary files (sorted by name), a text file listing
/// paths, "builtin:synth[:count=N]" (procedural, no files), or tables in memory.

#include <merlfit/merl.h>

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace merlfit {

class Basis {
public:
    virtual ~Basis() = default;

    /// Opens a basis from `spec` (directory, list file or builtin:synth[:count=N])
    /// and drops the materials named in `exclude` (an unknown name is an error,
    /// as is an empty result). Returns nullptr and sets `error` on failure.
    static std::shared_ptr<Basis> open(
        const std::string& spec, const std::vector<std::string>& exclude, std::string& error);

    /// A basis over tables already in memory (e.g. one file for --render).
    static std::shared_ptr<Basis> from_tables(std::vector<MerlTable> tables);

    /// Number of materials n.
    std::size_t materials() const { return m_names.size(); }
    /// Number of single-channel basis BRDFs, 3n.
    std::size_t brdfs() const { return 3 * m_names.size(); }
    /// Material names in basis order.
    const std::vector<std::string>& names() const { return m_names; }
    /// Hex digest of everything the basis values depend on (see basis.cpp).
    const std::string& digest() const { return m_digest; }
    /// Human-readable origin ("builtin:synth:count=100", a directory, …).
    const std::string& source() const { return m_source; }

    /// Physical values of material m at `nbins` bins: out[c·nbins + k] for
    /// channel c of bins[k]; missing measurements as -1. Thread-safe; keeps
    /// no per-call state beyond `out`. File bases read just those bins through
    /// bounded preads (no double table; the page cache is shared; a file
    /// truncated meanwhile is an error), so n threads gathering at once hold
    /// no whole material; they keep a material's file open after its first
    /// gather. The builtin basis evaluates the analytic materials at the bin
    /// centres.
    virtual bool gather(std::size_t m, const uint32_t* bins, std::size_t nbins, float* out,
        std::string& error) const = 0;

    /// Bins of material m that cost about as much to gather together as one
    /// of them alone: aligned runs of this many (1 when each bin has its own
    /// cost, as for computed materials; 256 for MERL files, read by the page).
    /// A caller that will need scattered bins over time gathers whole runs.
    virtual uint32_t bins_per_read(std::size_t m) const
    {
        (void)m;
        return 1;
    }

    /// The basis whose materials this one keeps a part of (a basis opened
    /// with `exclude`), with their indices in it in `kept`; null for any
    /// other. Results made per material of that basis hold for this one: the
    /// basis images of the whole basis, cached, serve an exclusion of it.
    virtual const Basis* subset_of(std::vector<std::size_t>& kept) const
    {
        (void)kept;
        return nullptr;
    }

protected:
    /// False with a message naming m and the material count when m is out of range.
    bool check_material(std::size_t m, std::string& error) const;

    std::vector<std::string> m_names;
    std::string m_digest;
    std::string m_source;
};

/// Splits "a,b,c" at commas (empty fields dropped), as material lists are written.
std::vector<std::string> split_names(const std::string& list);
/// Joins names with commas.
std::string join_names(const std::vector<std::string>& names);

/// Writes the count-N synthetic database as MERL files DIR/<name>.binary.
/// `progress` (may be null) is called with (done, total).
bool write_synth_basis(const std::string& dir, int count, std::string& error,
    void (*progress)(int done, int total, void* user) = nullptr, void* user = nullptr);

} // namespace merlfit
