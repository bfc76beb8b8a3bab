#pragma once
/// \file blob.h
/// The one serializer of cache entry payloads (cache.h stores them): a tag
/// string and a format version, then little fields in order. A reader never
/// trusts a length: every count is checked against the bytes left before
/// anything is allocated, and any failure leaves `ok` false. What the fields
/// mean is checked by the owner of the entry after reading (ranges, sizes,
/// finiteness): a checksum only proves the bytes are the ones written.

#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

namespace merlfit {

class BlobWriter {
public:
    /// Starts a payload with its tag and format version.
    BlobWriter(const std::string& tag, int64_t version)
    {
        str(tag);
        i64(version);
    }
    void raw(const void* p, std::size_t n)
    {
        const char* c = static_cast<const char*>(p);
        m_bytes.insert(m_bytes.end(), c, c + n);
    }
    void i64(int64_t v) { raw(&v, sizeof v); }
    void f64(double v) { raw(&v, sizeof v); }
    void str(const std::string& s)
    {
        i64(int64_t(s.size()));
        raw(s.data(), s.size());
    }
    template <class T> void vec(const std::vector<T>& v)
    {
        i64(int64_t(v.size()));
        raw(v.data(), v.size() * sizeof(T));
    }
    /// Appends `count` values of T from `p` after their count (large arrays).
    template <class T> void array(const T* p, std::size_t count)
    {
        i64(int64_t(count));
        raw(p, count * sizeof(T));
    }
    std::vector<char>& bytes() { return m_bytes; }

private:
    std::vector<char> m_bytes;
};

class BlobReader {
public:
    /// Reads the tag and version; `ok` is false unless both match.
    BlobReader(const std::vector<char>& bytes, const std::string& tag, int64_t version)
        : BlobReader(bytes.data(), bytes.size(), tag, version)
    {
    }
    BlobReader(const char* data, std::size_t size, const std::string& tag, int64_t version)
        : m_data(data)
        , m_size(size)
    {
        ok = str() == tag && i64() == version && ok;
    }
    bool raw(void* p, std::size_t n)
    {
        if (!ok || n > m_size - m_pos)
            return ok = false;
        if (n)
            std::memcpy(p, m_data + m_pos, n);
        m_pos += n;
        return true;
    }
    int64_t i64()
    {
        int64_t v = 0;
        raw(&v, sizeof v);
        return v;
    }
    double f64()
    {
        double v = 0;
        raw(&v, sizeof v);
        return v;
    }
    std::string str()
    {
        std::size_t n = count(1);
        std::string s(n, '\0');
        raw(&s[0], n);
        return s;
    }
    template <class T> std::vector<T> vec()
    {
        std::size_t n = count(sizeof(T));
        std::vector<T> v(n);
        raw(v.data(), n * sizeof(T));
        return v;
    }
    /// True when every byte was read and nothing failed.
    bool done() const { return ok && m_pos == m_size; }
    /// Bytes read so far.
    std::size_t position() const { return m_pos; }

    bool ok = true;

private:
    // A count that fits in the bytes left (0 after a failure).
    std::size_t count(std::size_t elem)
    {
        int64_t n = i64();
        if (!ok || n < 0 || uint64_t(n) > (m_size - m_pos) / elem) {
            ok = false;
            return 0;
        }
        return std::size_t(n);
    }

    const char* m_data;
    std::size_t m_size;
    std::size_t m_pos = 0;
};

/// True when all values are finite (and >= lo).
template <class T> bool all_finite(const T* p, std::size_t n, double lo = -HUGE_VAL)
{
    for (std::size_t i = 0; i < n; ++i)
        if (!(std::isfinite(p[i]) && p[i] >= lo))
            return false;
    return true;
}

/// The array of floats that ends a payload (BlobWriter::array or vec), the
/// fields before it read by `head`, which returns the count they call for
/// (< 0: not an entry of ours); false, `values` untouched, for any other
/// shape. cache_read_floats (cache.h) reads such an entry from its file.
template <class Head>
bool floats_from_blob(const std::vector<char>& blob, const std::string& tag, int64_t version,
    Head head, std::vector<float>& values)
{
    BlobReader r(blob, tag, version);
    const int64_t want = head(r);
    std::vector<float> v = r.vec<float>();
    if (!r.done() || want < 0 || int64_t(v.size()) != want)
        return false;
    values = std::move(v);
    return true;
}

struct ClassModel;
struct BasisImages;

namespace detail {

/// The readers of cache entries (classes.cpp, render_cache.cpp, …): true only
/// for a well-formed payload whose content is valid for `dims` reduced
/// dimensions and `brdfs` basis BRDFs (resp. `pixels` × `brdfs` images).
bool class_model_from_blob(
    const std::vector<char>& blob, int dims, std::size_t brdfs, ClassModel& model);
bool basis_images_from_blob(
    const std::vector<char>& blob, std::size_t pixels, std::size_t brdfs, BasisImages& images);
/// The class model's lattice values of a whole basis (classes.cpp): `brdfs`
/// planes of `bins` finite values.
bool lattice_from_blob(
    const std::vector<char>& blob, std::size_t brdfs, std::size_t bins, std::vector<float>& values);
/// A mixture's whole table (mixture_cache.cpp): 3 finite values per MERL bin.
bool mixture_table_from_blob(const std::vector<char>& blob, std::vector<float>& table);

} // namespace detail

} // namespace merlfit
