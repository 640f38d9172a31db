// HDF5 result files: run files, the assembled study file and its /summary table.
// The layout is documented in docs/results-format.md; keep the two in step.
//
// C API only. Every call is checked; a failure throws std::runtime_error naming the file, what
// was being written or read, and HDF5's innermost error message. Every identifier is owned by
// an RAII Handle, so nothing leaks when an exception unwinds. All public functions take one
// process-wide lock: HDF5 is serialised behind a global lock anyway, and the batch runner calls
// these from one writer thread.
#include "wiresim/results_file.hpp"

#include <fcntl.h>
#include <hdf5.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "wiresim/fields.hpp"
#include "wiresim/limits.hpp"
#include "wiresim/monte_carlo.hpp"
#include "wiresim/regressor.hpp"
#include "wiresim/version.hpp"

namespace wiresim {

namespace {

constexpr const char* kStudyFormat = "wiresim-study-4";  // 2: limit columns, limits_report;
// 3: one unit per column, max_tension (attribute and columns), the elastic figures as columns;
// 4: rig_unrealisable_intervals (attribute and columns), status non_finite, the elastic plant's
// limits verdict
constexpr const char* kRunFormat = "wiresim-run-3";  // 2: as study format 3; 3: as 4
constexpr hsize_t kSeriesChunkRows = 1024;
constexpr unsigned kDeflateLevel = 1;  // doubles barely compress: favour speed
// A series smaller than this (rows x width x 8 bytes) is one chunk of the whole series with a
// Fletcher-32 checksum and no shuffle or deflate: deflate saves a quarter of a few kB there and
// was most of the writer thread's work (docs/performance.md, "Per-run overhead of a study").
constexpr hsize_t kSmallSeriesBytes = 64 * 1024;
// The study file's blocks are reserved this far ahead of what it holds, so that most runs need
// no reservation (no flush, no syscall): see PartFile::reserve.
constexpr std::uint64_t kReserveAhead = 16u << 20;
constexpr std::size_t kEventKindLength = 24;  // longest kind, "surface_crossing", fits
constexpr std::size_t kStatusLength = 16;
constexpr std::size_t kMessageLength = 160;

std::mutex& hdf5_mutex() {
  static std::mutex mutex;
  return mutex;
}

RunStatus parse_status(const std::string& text, const std::string& file) {
  for (RunStatus s :
       {RunStatus::ok, RunStatus::solver_failure, RunStatus::chattering, RunStatus::pitch_guard,
        RunStatus::invalid, RunStatus::plant_limit, RunStatus::non_finite})
    if (text == to_string(s)) return s;
  throw std::runtime_error("results file '" + file + "': unknown run status '" + text + "'");
}

EventKind parse_event_kind(const std::string& text, const std::string& file) {
  for (EventKind k :
       {EventKind::surface_crossing, EventKind::sliding_entry, EventKind::sliding_exit,
        EventKind::boundary_layer, EventKind::wire_push, EventKind::wire_pull,
        EventKind::trolley_limit, EventKind::trolley_back, EventKind::slack, EventKind::taut,
        EventKind::stop_arrive, EventKind::stop_leave, EventKind::unrealisable})
    if (text == to_string(k)) return k;
  throw std::runtime_error("results file '" + file + "': unknown event kind '" + text + "'");
}

// ---------------------------------------------------------------------------------------------
// Error handling and handles.

/// Turns HDF5's automatic error printing off for the lifetime of the object, then restores it.
class ErrorPrintingOff {
 public:
  ErrorPrintingOff() {
    saved_ = H5Eget_auto2(H5E_DEFAULT, &func_, &data_) >= 0;
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  }
  ~ErrorPrintingOff() {
    if (saved_) H5Eset_auto2(H5E_DEFAULT, func_, data_);
  }
  ErrorPrintingOff(const ErrorPrintingOff&) = delete;
  ErrorPrintingOff& operator=(const ErrorPrintingOff&) = delete;

 private:
  H5E_auto2_t func_ = nullptr;
  void* data_ = nullptr;
  bool saved_ = false;
};

herr_t innermost_error(unsigned n, const H5E_error2_t* err, void* client) {
  if (n == 0 && err != nullptr) {
    auto* out = static_cast<std::string*>(client);
    *out = std::string(err->func_name ? err->func_name : "?") + ": " + (err->desc ? err->desc : "");
  }
  return 0;
}

/// HDF5's innermost message on the default error stack (then cleared), or "".
std::string hdf5_error_detail() {
  std::string detail;
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_DOWNWARD, innermost_error, &detail);
  H5Eclear2(H5E_DEFAULT);
  return detail;
}

/// An HDF5 identifier with the function that closes it.
class Handle {
 public:
  using Closer = herr_t (*)(hid_t);
  Handle() = default;
  Handle(hid_t id, Closer closer) : id_(id), closer_(closer) {}
  Handle(Handle&& other) noexcept
      : id_(std::exchange(other.id_, H5I_INVALID_HID)), closer_(other.closer_) {}
  Handle& operator=(Handle&& other) noexcept {
    if (this != &other) {
      reset();
      id_ = std::exchange(other.id_, H5I_INVALID_HID);
      closer_ = other.closer_;
    }
    return *this;
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  ~Handle() { reset(); }

  hid_t get() const { return id_; }
  operator hid_t() const { return id_; }  // NOLINT: handles stand for their identifiers
  /// Closes now and reports HDF5's status (for H5Fclose, whose success the rename waits on).
  herr_t close() {
    herr_t status = 0;
    if (id_ >= 0 && closer_ != nullptr) status = closer_(id_);
    id_ = H5I_INVALID_HID;
    return status;
  }

 private:
  void reset() {
    if (id_ >= 0 && closer_ != nullptr) closer_(id_);
    id_ = H5I_INVALID_HID;
  }
  hid_t id_ = H5I_INVALID_HID;
  Closer closer_ = nullptr;
};

/// The file being written or read, for messages: every check names it and the operation.
class Io {
 public:
  explicit Io(std::string file) : file_(std::move(file)) {}
  const std::string& file() const { return file_; }

  [[noreturn]] void fail(const std::string& what) const {
    const std::string detail = hdf5_error_detail();
    throw std::runtime_error("results file '" + file_ + "': " + what +
                             (detail.empty() ? "" : " (HDF5: " + detail + ")"));
  }
  void check(herr_t status, const std::string& what) const {
    if (status < 0) fail(what);
  }
  Handle own(hid_t id, Handle::Closer closer, const std::string& what) const {
    if (id < 0) fail(what);
    return Handle(id, closer);
  }

 private:
  std::string file_;
};

// ---------------------------------------------------------------------------------------------
// Types and dataspaces.

/// Every string in the file is UTF-8 (HDF5 does not convert between ASCII and UTF-8 strings,
/// so a C reader's memory type must say UTF-8 too). Fixed-length strings are null-padded.
Handle string_type(const Io& io, std::size_t fixed_length = 0, H5T_cset_t cset = H5T_CSET_UTF8) {
  Handle type = io.own(H5Tcopy(H5T_C_S1), H5Tclose, "copying the string type");
  io.check(H5Tset_size(type, fixed_length == 0 ? H5T_VARIABLE : fixed_length),
           "sizing the string type");
  io.check(H5Tset_cset(type, cset), "setting the string character set");
  if (fixed_length != 0) io.check(H5Tset_strpad(type, H5T_STR_NULLPAD), "setting string padding");
  return type;
}

Handle scalar_space(const Io& io) {
  return io.own(H5Screate(H5S_SCALAR), H5Sclose, "creating a scalar dataspace");
}

Handle simple_space(const Io& io, const std::vector<hsize_t>& dims) {
  return io.own(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr), H5Sclose,
                "creating a dataspace");
}

// ---------------------------------------------------------------------------------------------
// Attributes (written).

void write_attribute(const Io& io, hid_t loc, const char* name, hid_t file_type, hid_t mem_type,
                     hid_t space, const void* data) {
  const std::string what = std::string("attribute '") + name + "'";
  Handle attr = io.own(H5Acreate2(loc, name, file_type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose,
                       "creating " + what);
  io.check(H5Awrite(attr, mem_type, data), "writing " + what);
}

void attr_string(const Io& io, hid_t loc, const char* name, const std::string& value) {
  Handle type = string_type(io);
  Handle space = scalar_space(io);
  const char* text = value.c_str();
  write_attribute(io, loc, name, type, type, space, &text);
}

void attr_strings(const Io& io, hid_t loc, const char* name,
                  const std::vector<std::string>& values) {
  Handle type = string_type(io);
  Handle space = simple_space(io, {values.size()});
  std::vector<const char*> texts;
  for (const auto& v : values) texts.push_back(v.c_str());
  const char* none = nullptr;
  write_attribute(io, loc, name, type, type, space, texts.empty() ? &none : texts.data());
}

void attr_double(const Io& io, hid_t loc, const char* name, double value) {
  Handle space = scalar_space(io);
  write_attribute(io, loc, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, space, &value);
}

/// A float64 attribute of shape `dims` from row-major `data`.
void attr_doubles(const Io& io, hid_t loc, const char* name, const double* data,
                  const std::vector<hsize_t>& dims) {
  Handle space = simple_space(io, dims);
  write_attribute(io, loc, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, space, data);
}

void attr_vec3(const Io& io, hid_t loc, const char* name, const Vec3& v) {
  attr_doubles(io, loc, name, v.data(), {3});
}

void attr_int64(const Io& io, hid_t loc, const char* name, long long value) {
  const std::int64_t v = value;
  Handle space = scalar_space(io);
  write_attribute(io, loc, name, H5T_STD_I64LE, H5T_NATIVE_INT64, space, &v);
}

void attr_int32(const Io& io, hid_t loc, const char* name, int value) {
  const std::int32_t v = value;
  Handle space = scalar_space(io);
  write_attribute(io, loc, name, H5T_STD_I32LE, H5T_NATIVE_INT32, space, &v);
}

/// Booleans are uint8 0/1 everywhere in the file.
void attr_bool(const Io& io, hid_t loc, const char* name, bool value) {
  const std::uint8_t v = value ? 1 : 0;
  Handle space = scalar_space(io);
  write_attribute(io, loc, name, H5T_STD_U8LE, H5T_NATIVE_UINT8, space, &v);
}

// ---------------------------------------------------------------------------------------------
// Attributes (read).

Handle open_attribute(const Io& io, hid_t loc, const char* name) {
  return io.own(H5Aopen(loc, name, H5P_DEFAULT), H5Aclose,
                std::string("opening attribute '") + name + "'");
}

hssize_t attribute_points(const Io& io, hid_t attr, const char* name) {
  Handle space = io.own(H5Aget_space(attr), H5Sclose,
                        std::string("reading the shape of attribute '") + name + "'");
  const hssize_t n = H5Sget_simple_extent_npoints(space);
  if (n < 0) io.fail(std::string("reading the size of attribute '") + name + "'");
  return n;
}

/// Reads numeric attribute `name` (any stored numeric type, converted) into `out` (n values).
void read_numeric(const Io& io, hid_t loc, const char* name, hid_t mem_type, void* out,
                  hssize_t n) {
  Handle attr = open_attribute(io, loc, name);
  if (attribute_points(io, attr, name) != n)
    throw std::runtime_error("results file '" + io.file() + "': attribute '" + name +
                             "' does not hold " + std::to_string(n) + " values");
  io.check(H5Aread(attr, mem_type, out), std::string("reading attribute '") + name + "'");
}

double read_double(const Io& io, hid_t loc, const char* name) {
  double v = 0.0;
  read_numeric(io, loc, name, H5T_NATIVE_DOUBLE, &v, 1);
  return v;
}

long long read_int64(const Io& io, hid_t loc, const char* name) {
  std::int64_t v = 0;
  read_numeric(io, loc, name, H5T_NATIVE_INT64, &v, 1);
  return v;
}

bool read_bool(const Io& io, hid_t loc, const char* name) { return read_int64(io, loc, name) != 0; }

Vec3 read_vec3(const Io& io, hid_t loc, const char* name) {
  Vec3 v;
  read_numeric(io, loc, name, H5T_NATIVE_DOUBLE, v.data(), 3);
  return v;
}

bool has_attribute(const Io& io, hid_t loc, const char* name) {
  const htri_t e = H5Aexists(loc, name);
  if (e < 0) io.fail(std::string("looking for attribute '") + name + "'");
  return e > 0;
}

/// Reads a string attribute, scalar or 1-D, variable- or fixed-length.
std::vector<std::string> read_strings(const Io& io, hid_t loc, const char* name) {
  Handle attr = open_attribute(io, loc, name);
  const std::string what = std::string("reading string attribute '") + name + "'";
  Handle file_type = io.own(H5Aget_type(attr), H5Tclose, what);
  if (H5Tget_class(file_type) != H5T_STRING)
    throw std::runtime_error("results file '" + io.file() + "': attribute '" + name +
                             "' is not a string");
  const auto n = static_cast<std::size_t>(attribute_points(io, attr, name));
  const H5T_cset_t cset = H5Tget_cset(file_type);  // read as stored: ASCII or UTF-8
  if (cset < 0) io.fail(what);
  std::vector<std::string> out;
  const htri_t variable = H5Tis_variable_str(file_type);
  if (variable < 0) io.fail(what);
  if (variable > 0) {
    Handle type = string_type(io, 0, cset);
    Handle space = io.own(H5Aget_space(attr), H5Sclose, what);
    std::vector<char*> texts(std::max<std::size_t>(n, 1), nullptr);
    io.check(H5Aread(attr, type, texts.data()), what);
    for (std::size_t i = 0; i < n; ++i) out.emplace_back(texts[i] ? texts[i] : "");
    if (n > 0) io.check(H5Dvlen_reclaim(type, space, H5P_DEFAULT, texts.data()), what);
  } else {
    const std::size_t size = H5Tget_size(file_type);
    if (size == 0) io.fail(what);
    Handle type = string_type(io, size, cset);
    std::vector<char> buffer(size * std::max<std::size_t>(n, 1), '\0');
    io.check(H5Aread(attr, type, buffer.data()), what);
    for (std::size_t i = 0; i < n; ++i) {
      const char* p = buffer.data() + i * size;
      out.emplace_back(p, strnlen(p, size));
    }
  }
  return out;
}

std::string read_string(const Io& io, hid_t loc, const char* name) {
  auto values = read_strings(io, loc, name);
  if (values.size() != 1)
    throw std::runtime_error("results file '" + io.file() + "': attribute '" + name +
                             "' is not a single string");
  return values.front();
}

// ---------------------------------------------------------------------------------------------
// Groups and datasets.

Handle create_group(const Io& io, hid_t loc, const std::string& name) {
  return io.own(H5Gcreate2(loc, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose,
                "creating group '" + name + "'");
}

Handle open_group(const Io& io, hid_t loc, const std::string& name) {
  return io.own(H5Gopen2(loc, name.c_str(), H5P_DEFAULT), H5Gclose, "opening group '" + name + "'");
}

/// A small contiguous float64 dataset of shape `dims` from row-major `data`.
void write_matrix(const Io& io, hid_t loc, const char* name, const double* data,
                  const std::vector<hsize_t>& dims) {
  const std::string what = std::string("dataset '") + name + "'";
  Handle space = simple_space(io, dims);
  Handle set =
      io.own(H5Dcreate2(loc, name, H5T_IEEE_F64LE, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
             H5Dclose, "creating " + what);
  io.check(H5Dwrite(set, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, data),
           "writing " + what);
}

/// series/<name>: float64, shape (samples, width) or (samples,) for width 1; attributes unit,
/// description. Below kSmallSeriesBytes one chunk of the whole series with a Fletcher-32
/// checksum; from there chunked by kSeriesChunkRows rows, shuffled and deflated at
/// kDeflateLevel (docs/results-format.md).
void write_channel(const Io& io, hid_t series, const Channel& channel) {
  const std::string what = "series '" + channel.name + "'";
  if (channel.name.empty() || channel.name.find('/') != std::string::npos || channel.name == "." ||
      channel.name == "..")
    throw std::runtime_error("results file '" + io.file() + "': invalid channel name '" +
                             channel.name + "'");
  if (channel.width <= 0 || channel.data.size() % static_cast<std::size_t>(channel.width) != 0)
    throw std::runtime_error("results file '" + io.file() + "': " + what + " has " +
                             std::to_string(channel.data.size()) +
                             " values, not a multiple of its width " +
                             std::to_string(channel.width));
  const auto rows = static_cast<hsize_t>(channel.samples());
  std::vector<hsize_t> dims{rows};
  if (channel.width > 1) dims.push_back(static_cast<hsize_t>(channel.width));
  Handle space = simple_space(io, dims);
  Handle dcpl = io.own(H5Pcreate(H5P_DATASET_CREATE), H5Pclose, "creating properties of " + what);
  if (rows > 0) {  // a chunk may not exceed a fixed dimension, so empty series stay contiguous
    const bool small = channel.data.size() * sizeof(double) < kSmallSeriesBytes;
    std::vector<hsize_t> chunk = dims;
    chunk[0] = small ? rows : std::min(rows, kSeriesChunkRows);
    io.check(H5Pset_chunk(dcpl, static_cast<int>(chunk.size()), chunk.data()),
             "setting the chunks of " + what);
    if (small) {
      io.check(H5Pset_fletcher32(dcpl), "setting the checksum filter of " + what);
    } else {
      io.check(H5Pset_shuffle(dcpl), "setting the shuffle filter of " + what);
      io.check(H5Pset_deflate(dcpl, kDeflateLevel), "setting the deflate filter of " + what);
    }
  }
  Handle set = io.own(H5Dcreate2(series, channel.name.c_str(), H5T_IEEE_F64LE, space, H5P_DEFAULT,
                                 dcpl, H5P_DEFAULT),
                      H5Dclose, "creating " + what);
  if (rows > 0)
    io.check(H5Dwrite(set, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, channel.data.data()),
             "writing " + what);
  attr_string(io, set, "unit", channel.unit);
  attr_string(io, set, "description", channel.description);
}

// ---------------------------------------------------------------------------------------------
// Packed compound tables (events, summary): a list of fields, a row buffer, one type.

struct Field {
  enum class Kind { f64, i32, i64, u8, str };
  std::string name;
  Kind kind = Kind::f64;
  std::size_t length = 0;  ///< str: bytes, null-padded
  std::size_t offset = 0;
  std::size_t size() const {
    switch (kind) {
      case Kind::f64:
        return 8;
      case Kind::i32:
        return 4;
      case Kind::i64:
        return 8;
      case Kind::u8:
        return 1;
      case Kind::str:
        return length;
    }
    return 0;
  }
};

class Table {
 public:
  explicit Table(std::string what) : what_(std::move(what)) {}

  void add(std::string name, Field::Kind kind, std::size_t length = 0) {
    for (const auto& f : fields_)
      if (f.name == name) throw std::runtime_error(what_ + ": two columns named '" + name + "'");
    Field f{std::move(name), kind, std::max<std::size_t>(length, 1), row_size_};
    row_size_ += f.size();
    fields_.push_back(std::move(f));
  }
  std::size_t row_size() const { return row_size_; }

  /// The row-major buffer of `rows` rows, zero-filled.
  void resize(std::size_t rows) { buffer_.assign(rows * row_size_, '\0'); }

  void set(std::size_t row, const std::string& name, double v) {
    put(row, name, Field::Kind::f64, &v);
  }
  void set_i32(std::size_t row, const std::string& name, int v) {
    const std::int32_t x = v;
    put(row, name, Field::Kind::i32, &x);
  }
  void set_i64(std::size_t row, const std::string& name, long long v) {
    const std::int64_t x = v;
    put(row, name, Field::Kind::i64, &x);
  }
  void set_bool(std::size_t row, const std::string& name, bool v) {
    const std::uint8_t x = v ? 1 : 0;
    put(row, name, Field::Kind::u8, &x);
  }
  /// Strings longer than the field are cut at a UTF-8 character boundary.
  void set_text(std::size_t row, const std::string& name, const std::string& text) {
    const Field& f = field(name, Field::Kind::str);
    std::size_t n = std::min(text.size(), f.length);
    while (n > 0 && n < text.size() && (static_cast<unsigned char>(text[n]) & 0xC0) == 0x80) --n;
    std::memcpy(buffer_.data() + row * row_size_ + f.offset, text.data(), n);
  }

  /// The compound type, one member per field at its packed offset.
  Handle type(const Io& io) const {
    Handle t = io.own(H5Tcreate(H5T_COMPOUND, row_size_), H5Tclose,
                      "creating the compound type of " + what_);
    for (const auto& f : fields_) {
      Handle text;
      hid_t member = H5T_NATIVE_DOUBLE;
      switch (f.kind) {
        case Field::Kind::f64:
          member = H5T_NATIVE_DOUBLE;
          break;
        case Field::Kind::i32:
          member = H5T_NATIVE_INT32;
          break;
        case Field::Kind::i64:
          member = H5T_NATIVE_INT64;
          break;
        case Field::Kind::u8:
          member = H5T_NATIVE_UINT8;
          break;
        case Field::Kind::str:
          text = string_type(io, f.length);
          member = text;
          break;
      }
      io.check(H5Tinsert(t, f.name.c_str(), f.offset, member),
               "adding column '" + f.name + "' to " + what_);
    }
    return t;
  }

  /// Writes the table as 1-D dataset `name` at `loc` (zero rows allowed).
  Handle write(const Io& io, hid_t loc, const char* name) const {
    Handle t = type(io);
    const auto rows = static_cast<hsize_t>(row_size_ ? buffer_.size() / row_size_ : 0);
    Handle space = simple_space(io, {rows});
    Handle set = io.own(H5Dcreate2(loc, name, t, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
                        H5Dclose, "creating " + what_);
    if (rows > 0)
      io.check(H5Dwrite(set, t, H5S_ALL, H5S_ALL, H5P_DEFAULT, buffer_.data()), "writing " + what_);
    return set;
  }

 private:
  const Field& field(const std::string& name, Field::Kind kind) const {
    for (const auto& f : fields_)
      if (f.name == name && f.kind == kind) return f;
    throw std::logic_error(what_ + ": no column '" + name + "' of that type");
  }
  void put(std::size_t row, const std::string& name, Field::Kind kind, const void* v) {
    const Field& f = field(name, kind);
    std::memcpy(buffer_.data() + row * row_size_ + f.offset, v, f.size());
  }

  std::string what_;
  std::vector<Field> fields_;
  std::size_t row_size_ = 0;
  std::vector<char> buffer_;
};

/// events: compound (t f8, kind string, index i4, value f8), one row per recorded event.
void write_events(const Io& io, hid_t run, const std::vector<Event>& events) {
  Table table("the event table");
  table.add("t", Field::Kind::f64);
  table.add("kind", Field::Kind::str, kEventKindLength);
  table.add("index", Field::Kind::i32);
  table.add("value", Field::Kind::f64);
  table.resize(events.size());
  for (std::size_t i = 0; i < events.size(); ++i) {
    table.set(i, "t", events[i].t);
    table.set_text(i, "kind", to_string(events[i].kind));
    table.set_i32(i, "index", events[i].index);
    table.set(i, "value", events[i].value);
  }
  table.write(io, run, "events");
}

std::vector<Event> read_events(const Io& io, hid_t run) {
  struct Row {
    double t;
    char kind[kEventKindLength];
    std::int32_t index;
    double value;
  };
  Handle set = io.own(H5Dopen2(run, "events", H5P_DEFAULT), H5Dclose, "opening the events");
  Handle space = io.own(H5Dget_space(set), H5Sclose, "reading the shape of the events");
  const hssize_t n = H5Sget_simple_extent_npoints(space);
  if (n < 0) io.fail("reading the size of the events");
  Handle type = io.own(H5Tcreate(H5T_COMPOUND, sizeof(Row)), H5Tclose, "creating the event type");
  Handle kind = string_type(io, kEventKindLength);
  io.check(H5Tinsert(type, "t", HOFFSET(Row, t), H5T_NATIVE_DOUBLE), "building the event type");
  io.check(H5Tinsert(type, "kind", HOFFSET(Row, kind), kind), "building the event type");
  io.check(H5Tinsert(type, "index", HOFFSET(Row, index), H5T_NATIVE_INT32),
           "building the event type");
  io.check(H5Tinsert(type, "value", HOFFSET(Row, value), H5T_NATIVE_DOUBLE),
           "building the event type");
  std::vector<Row> rows(static_cast<std::size_t>(n));
  if (n > 0)
    io.check(H5Dread(set, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, rows.data()), "reading the events");
  std::vector<Event> events;
  for (const auto& r : rows)
    events.push_back(
        {r.t, parse_event_kind(std::string(r.kind, strnlen(r.kind, kEventKindLength)), io.file()),
         r.index, r.value});
  return events;
}

// ---------------------------------------------------------------------------------------------
// The run group.

/// parameters/: the resolved scenario, as the field table records it (fields.hpp): one
/// attribute per recorded study key, plus the derived values (geometry matrices, load table).
void write_parameters(const Io& io, hid_t run, const RunSpec& spec) {
  Handle params = create_group(io, run, "parameters");
  std::map<std::string, Handle> groups;  // by path under parameters/
  std::function<hid_t(const std::string&)> group_at = [&](const std::string& path) -> hid_t {
    if (path.empty()) return params;
    if (const auto it = groups.find(path); it != groups.end()) return it->second;
    const auto slash = path.rfind('/');
    const hid_t parent = group_at(slash == std::string::npos ? "" : path.substr(0, slash));
    Handle g = create_group(io, parent, slash == std::string::npos ? path : path.substr(slash + 1));
    return groups.emplace(path, std::move(g)).first->second;
  };
  for (const ParameterRecord& r : parameter_records(spec)) {
    const hid_t g = group_at(r.group);
    const char* name = r.name.c_str();
    std::vector<hsize_t> dims(r.dims.begin(), r.dims.end());
    switch (r.kind) {
      case ParameterRecord::Kind::real:
        attr_double(io, g, name, r.reals.at(0));
        break;
      case ParameterRecord::Kind::int32:
        attr_int32(io, g, name, static_cast<int>(r.integer));
        break;
      case ParameterRecord::Kind::int64:
        attr_int64(io, g, name, r.integer);
        break;
      case ParameterRecord::Kind::flag:
        attr_bool(io, g, name, r.flag);
        break;
      case ParameterRecord::Kind::text:
        attr_string(io, g, name, r.text);
        break;
      case ParameterRecord::Kind::texts:
        attr_strings(io, g, name, r.texts);
        break;
      case ParameterRecord::Kind::reals:
        if (r.dataset)
          write_matrix(io, g, name, r.reals.data(), dims);
        else
          attr_doubles(io, g, name, r.reals.data(), dims);
        break;
    }
  }
}

// Every field of the summary structs, by name, once: the run group's attributes, the summary
// table's columns and the reader all go through these lists.
struct MetricField {
  const char* name;
  double TrackingMetrics::*member;
};
constexpr MetricField kMetricFields[] = {
    {"rms_position_manoeuvre", &TrackingMetrics::rms_position_manoeuvre},
    {"max_position_manoeuvre", &TrackingMetrics::max_position_manoeuvre},
    {"rms_position", &TrackingMetrics::rms_position},
    {"max_position", &TrackingMetrics::max_position},
    {"final_position", &TrackingMetrics::final_position},
    {"rms_attitude_manoeuvre", &TrackingMetrics::rms_attitude_manoeuvre},
    {"max_attitude_manoeuvre", &TrackingMetrics::max_attitude_manoeuvre},
    {"rms_attitude", &TrackingMetrics::rms_attitude},
    {"max_attitude", &TrackingMetrics::max_attitude},
    {"final_attitude", &TrackingMetrics::final_attitude},
};

struct CounterField {
  const char* name;  ///< with the solver_ prefix
  long SolverStatistics::*member;
};
constexpr CounterField kCounterFields[] = {
    {"solver_steps", &SolverStatistics::steps},
    {"solver_rhs_evals", &SolverStatistics::rhs_evals},
    {"solver_jac_evals", &SolverStatistics::jac_evals},
    {"solver_lin_setups", &SolverStatistics::lin_setups},
    {"solver_nonlin_iters", &SolverStatistics::nonlin_iters},
    {"solver_nonlin_conv_fails", &SolverStatistics::nonlin_conv_fails},
    {"solver_err_test_fails", &SolverStatistics::err_test_fails},
    {"solver_root_evals", &SolverStatistics::root_evals},
    {"solver_restarts", &SolverStatistics::restarts},
    {"solver_events", &SolverStatistics::events},
    {"solver_recorded_events", &SolverStatistics::recorded_events},
};

void write_run_attributes(const Io& io, hid_t run, const RunSpec& spec, const RunSummary& r) {
  attr_string(io, run, "id", r.id);
  attr_int32(io, run, "index", spec.index);
  attr_string(io, run, "status", to_string(r.status));
  attr_string(io, run, "message", r.message);
  attr_double(io, run, "t_end", r.t_end);
  attr_double(io, run, "wall_time", r.wall_time);
  for (const auto& f : kMetricFields) attr_double(io, run, f.name, r.metrics.*f.member);

  const Assumptions& a = r.assumptions;
  attr_bool(io, run, "loads_within_bounds", a.loads_within_bounds);
  attr_double(io, run, "worst_bound_ratio", a.worst_bound_ratio);
  attr_bool(io, run, "wires_pulling", a.wires_pulling);
  attr_double(io, run, "min_tension", a.min_tension);
  attr_int32(io, run, "min_tension_wire", a.min_tension_wire);
  attr_double(io, run, "min_tension_time", a.min_tension_time);
  attr_bool(io, run, "trolleys_on_rails", a.trolleys_on_rails);
  attr_vec3(io, run, "trolley_min", a.trolley_min);
  attr_vec3(io, run, "trolley_max", a.trolley_max);
  attr_vec3(io, run, "max_tension", a.max_tension);
  attr_bool(io, run, "pitch_ok", a.pitch_ok);
  attr_double(io, run, "worst_condition", a.worst_condition);
  attr_bool(io, run, "projection_active", a.projection_active);
  attr_int64(io, run, "projection_clips", a.projection_clips);

  for (const auto& f : kCounterFields) attr_int64(io, run, f.name, r.stats.*f.member);
  attr_double(io, run, "solver_last_step", r.stats.last_step);
  attr_doubles(io, run, "sliding_time", r.sliding_time.data(), {r.sliding_time.size()});
  if (r.rig.present) {
    // The elastic plant's figures (MODEL.md §10), per wire / trolley; counts as float64.
    const RigSummary& g = r.rig;
    auto counts = [](const std::array<int, 3>& c) {
      return std::array<double, 3>{double(c[0]), double(c[1]), double(c[2])};
    };
    const auto slack_events = counts(g.slack_events), arrivals = counts(g.arrivals),
               clipped = counts(g.clipped_intervals),
               unrealisable = counts(g.unrealisable_intervals);
    attr_doubles(io, run, "rig_min_tension", g.min_tension.data(), {3});
    attr_doubles(io, run, "rig_max_tension", g.max_tension.data(), {3});
    attr_doubles(io, run, "rig_slack_time", g.slack_time.data(), {3});
    attr_doubles(io, run, "rig_slack_events", slack_events.data(), {3});
    attr_doubles(io, run, "rig_stop_time", g.stop_time.data(), {3});
    attr_doubles(io, run, "rig_stop_arrivals", arrivals.data(), {3});
    attr_doubles(io, run, "rig_clipped_intervals", clipped.data(), {3});
    attr_doubles(io, run, "rig_clipped_time", g.clipped_time.data(), {3});
    attr_doubles(io, run, "rig_unrealisable_intervals", unrealisable.data(), {3});
  }
}

/// What the summary table needs from a run file.
struct RunRecord {
  RunSummary summary;
  int index = 0;
  std::vector<std::pair<std::string, std::string>> swept;
  std::string study_hash;
};

/// Name of entry k of /runs.
std::string run_name(const Io& io, hid_t runs, hsize_t k) {
  const ssize_t length =
      H5Lget_name_by_idx(runs, ".", H5_INDEX_NAME, H5_ITER_INC, k, nullptr, 0, H5P_DEFAULT);
  if (length < 0) io.fail("reading a run's name in /runs");
  std::string name(static_cast<std::size_t>(length) + 1, '\0');
  if (H5Lget_name_by_idx(runs, ".", H5_INDEX_NAME, H5_ITER_INC, k, name.data(), name.size(),
                         H5P_DEFAULT) < 0)
    io.fail("reading a run's name in /runs");
  name.resize(static_cast<std::size_t>(length));
  return name;
}

RunRecord read_run_group(const Io& io, hid_t file, hid_t runs, const std::string& name,
                         bool with_events);

RunRecord read_run_record(const Io& io, hid_t file, bool with_events) {
  Handle runs = open_group(io, file, "runs");
  H5G_info_t info;
  io.check(H5Gget_info(runs, &info), "listing /runs");
  if (info.nlinks != 1)
    throw std::runtime_error("results file '" + io.file() + "': /runs holds " +
                             std::to_string(info.nlinks) + " entries, not one run");
  return read_run_group(io, file, runs, run_name(io, runs, 0), with_events);
}

RunRecord read_run_group(const Io& io, hid_t file, hid_t runs, const std::string& name,
                         bool with_events) {
  Handle run = open_group(io, runs, name);

  RunRecord rec;
  RunSummary& r = rec.summary;
  r.id = read_string(io, run, "id");
  if (r.id != name)
    throw std::runtime_error("results file '" + io.file() + "': run group '" + name + "' has id '" +
                             r.id + "'");
  rec.index = static_cast<int>(read_int64(io, run, "index"));
  r.status = parse_status(read_string(io, run, "status"), io.file());
  r.message = read_string(io, run, "message");
  r.t_end = read_double(io, run, "t_end");
  r.wall_time = read_double(io, run, "wall_time");
  for (const auto& f : kMetricFields) r.metrics.*f.member = read_double(io, run, f.name);

  Assumptions& a = r.assumptions;
  a.loads_within_bounds = read_bool(io, run, "loads_within_bounds");
  a.worst_bound_ratio = read_double(io, run, "worst_bound_ratio");
  a.wires_pulling = read_bool(io, run, "wires_pulling");
  a.min_tension = read_double(io, run, "min_tension");
  a.min_tension_wire = static_cast<int>(read_int64(io, run, "min_tension_wire"));
  a.min_tension_time = read_double(io, run, "min_tension_time");
  a.trolleys_on_rails = read_bool(io, run, "trolleys_on_rails");
  a.trolley_min = read_vec3(io, run, "trolley_min");
  a.trolley_max = read_vec3(io, run, "trolley_max");
  // Run files of format 1 (resumed from an older engine's work directory) have no max_tension.
  a.max_tension = has_attribute(io, run, "max_tension") ? read_vec3(io, run, "max_tension")
                                                        : Vec3::Constant(std::nan(""));
  a.pitch_ok = read_bool(io, run, "pitch_ok");
  a.worst_condition = read_double(io, run, "worst_condition");
  a.projection_active = read_bool(io, run, "projection_active");
  a.projection_clips = read_int64(io, run, "projection_clips");

  for (const auto& f : kCounterFields)
    r.stats.*f.member = static_cast<long>(read_int64(io, run, f.name));
  r.stats.last_step = read_double(io, run, "solver_last_step");
  {
    Handle attr = open_attribute(io, run, "sliding_time");
    const hssize_t n = attribute_points(io, attr, "sliding_time");
    r.sliding_time.assign(static_cast<std::size_t>(n), 0.0);
    if (n > 0)
      io.check(H5Aread(attr, H5T_NATIVE_DOUBLE, r.sliding_time.data()),
               "reading attribute 'sliding_time'");
  }
  if (has_attribute(io, run, "rig_min_tension")) {
    // The elastic plant's figures (write_run_attributes); counts are stored as float64.
    RigSummary& g = r.rig;
    g.present = true;
    auto reals = [&](const char* name, std::array<double, 3>& out) {
      read_numeric(io, run, name, H5T_NATIVE_DOUBLE, out.data(), 3);
    };
    auto counts = [&](const char* name, std::array<int, 3>& out) {
      std::array<double, 3> v{};
      reals(name, v);
      for (int i = 0; i < 3; ++i) out[i] = static_cast<int>(v[i]);
    };
    reals("rig_min_tension", g.min_tension);
    reals("rig_max_tension", g.max_tension);
    reals("rig_slack_time", g.slack_time);
    counts("rig_slack_events", g.slack_events);
    reals("rig_stop_time", g.stop_time);
    counts("rig_stop_arrivals", g.arrivals);
    counts("rig_clipped_intervals", g.clipped_intervals);
    reals("rig_clipped_time", g.clipped_time);
    // since format 4; a run file of format 3 has none (0 intervals are not claimed: -1)
    if (has_attribute(io, run, "rig_unrealisable_intervals"))
      counts("rig_unrealisable_intervals", g.unrealisable_intervals);
    else
      g.unrealisable_intervals = {-1, -1, -1};
  }
  if (with_events) r.events = read_events(io, run);

  Handle params = open_group(io, run, "parameters");
  for (const auto& pair : read_strings(io, params, "swept")) {
    const auto eq = pair.find('=');
    if (eq == std::string::npos)
      throw std::runtime_error("results file '" + io.file() + "': swept entry '" + pair +
                               "' is not key=value");
    rec.swept.emplace_back(pair.substr(0, eq), pair.substr(eq + 1));
  }
  const htri_t has_hash = H5Aexists(file, "study_hash");
  if (has_hash < 0) io.fail("looking for attribute 'study_hash'");
  if (has_hash > 0) rec.study_hash = read_string(io, file, "study_hash");
  return rec;
}

// ---------------------------------------------------------------------------------------------
// Files.

void write_provenance(const Io& io, hid_t file, const Provenance& p, const char* format,
                      long long run_count) {
  attr_string(io, file, "study_path", p.study_path);
  attr_string(io, file, "study_text", p.study_text);
  attr_string(io, file, "study_hash", p.study_hash);
  attr_string(io, file, "engine_version", p.engine_version);
  attr_string(io, file, "git_revision", p.git_revision);
  attr_string(io, file, "created", p.created);
  attr_string(io, file, "command_line", p.command_line);
  attr_string(io, file, "format", format);
  attr_int64(io, file, "run_count", run_count);
}

/// A file being written as `path + ".part"`: removed unless commit() closed and renamed it.
class PartFile {
 public:
  explicit PartFile(const std::string& path) : path_(path), part_(path + ".part"), io_(part_) {
    Handle fapl = io_.own(H5Pcreate(H5P_FILE_ACCESS), H5Pclose, "creating file access properties");
    // SEMI: H5Fclose fails rather than silently deferring if an object were still open.
    io_.check(H5Pset_fclose_degree(fapl, H5F_CLOSE_SEMI), "setting the file close degree");
    file_ = io_.own(H5Fcreate(part_.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl), H5Fclose,
                    "creating the file");
  }
  ~PartFile() {
    if (!committed_) {
      file_.close();
      std::remove(part_.c_str());
    }
  }
  PartFile(const PartFile&) = delete;
  PartFile& operator=(const PartFile&) = delete;

  const Io& io() const { return io_; }
  hid_t file() const { return file_; }

  /// Makes sure `bytes` more can be written to the file before HDF5 tries: HDF5 1.10 crashes
  /// (SIGSEGV in H5Ocopy, or at exit in H5F__close_cb) when a write fails halfway through an
  /// object copy (issue 10, defect 2). Checks RLIMIT_FSIZE against the file's allocated size
  /// (H5Fget_filesize: the end of everything HDF5 has allocated, written or still cached) plus
  /// `bytes`, and reserves the disk blocks (fallocate, size unchanged) from the end of what is
  /// on disk to kReserveAhead beyond that need, so that the next runs find their blocks
  /// reserved already and cost no syscall. Throws naming the file, what was being written and
  /// the errno; the file stays consistent and is removed as usual.
  void reserve(std::uint64_t bytes, const std::string& what) {
    hsize_t allocated = 0;
    io_.check(H5Fget_filesize(file_, &allocated), "reading the file's size before " + what);
    const std::uint64_t need = static_cast<std::uint64_t>(allocated) + bytes;
    rlimit rl{};
    std::uint64_t limit = UINT64_MAX;
    if (::getrlimit(RLIMIT_FSIZE, &rl) == 0 && rl.rlim_cur != RLIM_INFINITY)
      limit = static_cast<std::uint64_t>(rl.rlim_cur);
    if (need > limit) no_space(EFBIG, bytes, what);
    if (need <= reserved_end_) return;
    struct stat st {};
    if (::stat(part_.c_str(), &st) != 0) no_space(errno, bytes, what);
    const auto on_disk = static_cast<std::uint64_t>(st.st_size);
    const int fd = ::open(part_.c_str(), O_WRONLY | O_CLOEXEC);
    if (fd < 0) no_space(errno, bytes, what);
    auto allocate = [&](std::uint64_t end) {
      if (end <= on_disk) return 0;
      return ::fallocate(fd, FALLOC_FL_KEEP_SIZE, static_cast<off_t>(on_disk),
                         static_cast<off_t>(end - on_disk)) == 0
                 ? 0
                 : errno;
    };
    // Ahead first; short of space for that, exactly what is needed (a disk that holds this
    // run but not 16 MB more is not full yet).
    const std::uint64_t ahead = std::min(limit, need + kReserveAhead);
    int e = allocate(ahead);
    std::uint64_t end = ahead;
    if (e == ENOSPC || e == EDQUOT || e == EFBIG) {
      e = allocate(need);
      end = need;
    }
    ::close(fd);
    // A file system without fallocate (EOPNOTSUPP) is left to HDF5; no space is not.
    if (e == ENOSPC || e == EDQUOT || e == EFBIG) no_space(e, bytes, what);
    if (e == 0) reserved_end_ = end;
  }

  /// Closes the file (every object in it must be closed by now), then renames it into place.
  /// The data reach the disk before the rename, and the rename before we go on, so a power
  /// loss leaves either no file or a complete one.
  void commit() {
    io_.check(file_.close(), "closing the file");
    sync_path(part_, O_RDONLY);
    if (std::rename(part_.c_str(), path_.c_str()) != 0)
      throw std::runtime_error("results file '" + part_ + "': cannot rename it to '" + path_ +
                               "': " + std::strerror(errno));
    sync_path(directory_of(path_), O_RDONLY | O_DIRECTORY);
    committed_ = true;
  }

  /// Closes the file and keeps it as PATH.part, complete, for commit_run_files() to sync and
  /// rename later.
  void close_unrenamed() {
    io_.check(file_.close(), "closing the file");
    committed_ = true;
  }

  static std::string directory_of(const std::string& path) {
    const std::size_t slash = path.find_last_of('/');
    return slash == std::string::npos ? std::string(".") : path.substr(0, slash);
  }

  [[noreturn]] void no_space(int e, std::uint64_t bytes, const std::string& what) const {
    throw std::runtime_error("results file '" + part_ + "': cannot write " + std::to_string(bytes) +
                             " more bytes for " + what + ": " + std::strerror(e) + " (errno " +
                             std::to_string(e) + ")");
  }

  static void sync_path(const std::string& p, int flags) {
    const int fd = ::open(p.c_str(), flags);
    if (fd < 0) return;  // best effort: the rename itself is what makes the file visible
    ::fsync(fd);
    ::close(fd);
  }

 private:
  std::string path_;
  std::string part_;
  Io io_;
  Handle file_;
  bool committed_ = false;
  std::uint64_t reserved_end_ = 0;  ///< the file's blocks are reserved up to here
};

Handle open_file(const Io& io) {
  return io.own(H5Fopen(io.file().c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose,
                "opening the file");
}

bool is_number(const std::string& text) {
  if (text.empty()) return false;
  char* end = nullptr;
  errno = 0;
  std::strtod(text.c_str(), &end);
  return end == text.c_str() + text.size() && errno != ERANGE;
}

constexpr const char* kColumnsDoc =
    "One row per run, in run order. Wires and trolleys are numbered 1-3 in column names, 0-2 in "
    "index columns.\n"
    "id, index: the run's id (run-NNNNN) and Cartesian index in the sweep.\n"
    "<dotted key> (one per swept key): the run's value, float64 if every run's value is a "
    "number, else a string.\n"
    "status: ok, solver_failure, chattering, pitch_guard, invalid, plant_limit or non_finite; "
    "message: why "
    "(cut to 160 bytes; the full text is the run group's attribute).\n"
    "rms_/max_/final_position[_manoeuvre]: |x - x_d| in m on the 1 ms grid, over [0, T_f] "
    "(_manoeuvre) or [0, horizon]; final = at the horizon.\n"
    "rms_/max_/final_attitude[_manoeuvre]: |theta - theta_d| (roll-pitch-yaw) in rad, same.\n"
    "t_end: simulated time reached, s.\n"
    "min_tension: N, least signed wire tension (negative: a wire would have to push); "
    "min_tension_wire: its wire, 0-2; min_tension_time: s.\n"
    "wires_pulling, trolleys_on_rails, loads_within_bounds, pitch_ok, projection_active: "
    "uint8 0/1.\n"
    "worst_bound_ratio: max_j |p_j - p_bar_j| / P_j (robust bounds held if <= 1).\n"
    "worst_condition: max 1-norm condition number of the distribution matrix B.\n"
    "projection_clips: how often the p_hat projection clipped an entry.\n"
    "events: the solver's mode changes (switching, sliding entry/exit, boundary layer).\n"
    "sliding_time_total: s, sliding time summed over the six components.\n"
    "solver_*: solver counters summed over every restart; solver_last_step in s.\n"
    "wall_time: s.\n"
    "trolley_min_1..3, trolley_max_1..3: m, least and greatest position of trolley 1-3.\n"
    "limits_ok: uint8 0/1, the run broke no physical limit of its plant; limits: the verdict "
    "text.\n"
    "max_tension_1..3: N, greatest tension of wire 1-3 (the tension series: signed commanded "
    "tension on the ideal plant, actual rope tension on the elastic plant).\n"
    "rig_* (elastic plant; NaN on the ideal plant, which has none of these): "
    "rig_min_tension_1..3, rig_max_tension_1..3: N, range of wire 1-3's actual tension; "
    "rig_slack_time_1..3: s slack; rig_slack_events_1..3: taut-to-slack transitions (count); "
    "rig_clipped_intervals_1..3: intervals with the tension command held at t_floor (count); "
    "rig_clipped_time_1..3: s; rig_stop_time_1..3: s trolley 1-3 spent at a rail end; "
    "rig_stop_arrivals_1..3: its arrivals there (count); rig_unrealisable_intervals_1..3: "
    "intervals with wire 1-3's command unrealisable (T_i along its rail or lambda_i* beyond the "
    "travel; count). Counts are float64.\n"
    "A figure never measured is NaN: every figure of an invalid run (it never started), and "
    "those a failed run ended before measuring.";

/// The elastic plant's per-wire and per-trolley figures (RigSummary) as /summary columns
/// NAME_1..3, in the order of the run attributes.
struct RigField {
  const char* name;
  double (*value)(const RigSummary&, int);
};
constexpr RigField kRigFields[] = {
    {"rig_min_tension", [](const RigSummary& g, int i) { return g.min_tension[i]; }},
    {"rig_max_tension", [](const RigSummary& g, int i) { return g.max_tension[i]; }},
    {"rig_slack_time", [](const RigSummary& g, int i) { return g.slack_time[i]; }},
    {"rig_slack_events", [](const RigSummary& g, int i) { return double(g.slack_events[i]); }},
    {"rig_clipped_intervals",
     [](const RigSummary& g, int i) { return double(g.clipped_intervals[i]); }},
    {"rig_clipped_time", [](const RigSummary& g, int i) { return g.clipped_time[i]; }},
    {"rig_stop_time", [](const RigSummary& g, int i) { return g.stop_time[i]; }},
    {"rig_stop_arrivals", [](const RigSummary& g, int i) { return double(g.arrivals[i]); }},
    {"rig_unrealisable_intervals",
     [](const RigSummary& g, int i) { return double(g.unrealisable_intervals[i]); }},
};

void write_summary(const Io& io, hid_t file, const std::vector<std::string>& swept_keys,
                   const std::vector<RunRecord>& records,
                   const std::vector<LimitsVerdict>& verdicts) {
  // Swept columns: float64 when every run's value parses as a number.
  std::vector<bool> numeric(swept_keys.size(), true);
  std::vector<std::size_t> text_length(swept_keys.size(), 1);
  auto value_of = [](const RunRecord& rec, const std::string& key) -> const std::string* {
    for (const auto& [k, v] : rec.swept)
      if (k == key) return &v;
    return nullptr;
  };
  for (std::size_t k = 0; k < swept_keys.size(); ++k)
    for (const auto& rec : records) {
      const std::string* v = value_of(rec, swept_keys[k]);
      if (v && !is_number(*v)) numeric[k] = false;
      if (v) text_length[k] = std::max(text_length[k], v->size());
    }
  std::size_t id_length = 1;
  for (const auto& rec : records) id_length = std::max(id_length, rec.summary.id.size());

  Table table("the summary table");
  table.add("id", Field::Kind::str, id_length);
  table.add("index", Field::Kind::i32);
  for (std::size_t k = 0; k < swept_keys.size(); ++k)
    table.add(swept_keys[k], numeric[k] ? Field::Kind::f64 : Field::Kind::str, text_length[k]);
  table.add("status", Field::Kind::str, kStatusLength);
  table.add("message", Field::Kind::str, kMessageLength);
  for (const auto& f : kMetricFields) table.add(f.name, Field::Kind::f64);
  table.add("t_end", Field::Kind::f64);
  table.add("min_tension", Field::Kind::f64);
  table.add("min_tension_wire", Field::Kind::i32);
  table.add("min_tension_time", Field::Kind::f64);
  table.add("wires_pulling", Field::Kind::u8);
  table.add("trolleys_on_rails", Field::Kind::u8);
  table.add("loads_within_bounds", Field::Kind::u8);
  table.add("pitch_ok", Field::Kind::u8);
  table.add("worst_bound_ratio", Field::Kind::f64);
  table.add("worst_condition", Field::Kind::f64);
  table.add("projection_active", Field::Kind::u8);
  table.add("projection_clips", Field::Kind::i64);
  table.add("events", Field::Kind::i64);
  table.add("sliding_time_total", Field::Kind::f64);
  for (const auto& f : kCounterFields) table.add(f.name, Field::Kind::i64);
  table.add("solver_last_step", Field::Kind::f64);
  table.add("wall_time", Field::Kind::f64);
  // Physical limits (limits.hpp; format 2): the trolley extents per trolley (one-based in the
  // name, as the verdict text), the verdict, and its text.
  for (int j = 1; j <= 3; ++j) {
    table.add("trolley_min_" + std::to_string(j), Field::Kind::f64);
    table.add("trolley_max_" + std::to_string(j), Field::Kind::f64);
  }
  table.add("limits_ok", Field::Kind::u8);
  std::size_t limits_length = 1;
  for (const auto& v : verdicts) limits_length = std::max(limits_length, v.text().size());
  table.add("limits", Field::Kind::str, limits_length);
  // Format 3: the greatest tension per wire, and the elastic plant's figures per wire and per
  // trolley (the rig_* run attributes), NaN on the ideal plant: not "no slack" but "no such
  // thing", so that a sum or mean over a mixed study skips the ideal runs.
  for (int j = 1; j <= 3; ++j) table.add("max_tension_" + std::to_string(j), Field::Kind::f64);
  for (const auto& f : kRigFields)
    for (int j = 1; j <= 3; ++j)
      table.add(std::string(f.name) + "_" + std::to_string(j), Field::Kind::f64);

  table.resize(records.size());
  for (std::size_t i = 0; i < records.size(); ++i) {
    const RunRecord& rec = records[i];
    const RunSummary& r = rec.summary;
    table.set_text(i, "id", r.id);
    table.set_i32(i, "index", rec.index);
    for (std::size_t k = 0; k < swept_keys.size(); ++k) {
      const std::string* v = value_of(rec, swept_keys[k]);
      if (numeric[k])
        table.set(i, swept_keys[k], v ? std::strtod(v->c_str(), nullptr) : std::nan(""));
      else
        table.set_text(i, swept_keys[k], v ? *v : std::string());
    }
    table.set_text(i, "status", to_string(r.status));
    table.set_text(i, "message", r.message);
    for (const auto& f : kMetricFields) table.set(i, f.name, r.metrics.*f.member);
    const Assumptions& a = r.assumptions;
    table.set(i, "t_end", r.t_end);
    table.set(i, "min_tension", a.min_tension);
    table.set_i32(i, "min_tension_wire", a.min_tension_wire);
    table.set(i, "min_tension_time", a.min_tension_time);
    table.set_bool(i, "wires_pulling", a.wires_pulling);
    table.set_bool(i, "trolleys_on_rails", a.trolleys_on_rails);
    table.set_bool(i, "loads_within_bounds", a.loads_within_bounds);
    table.set_bool(i, "pitch_ok", a.pitch_ok);
    table.set(i, "worst_bound_ratio", a.worst_bound_ratio);
    table.set(i, "worst_condition", a.worst_condition);
    table.set_bool(i, "projection_active", a.projection_active);
    table.set_i64(i, "projection_clips", a.projection_clips);
    table.set_i64(i, "events", r.stats.events);
    double sliding = 0.0;
    for (double s : r.sliding_time) sliding += s;
    table.set(i, "sliding_time_total", sliding);
    for (const auto& f : kCounterFields) table.set_i64(i, f.name, r.stats.*f.member);
    table.set(i, "solver_last_step", r.stats.last_step);
    table.set(i, "wall_time", r.wall_time);
    for (int j = 0; j < 3; ++j) {
      table.set(i, "trolley_min_" + std::to_string(j + 1), a.trolley_min(j));
      table.set(i, "trolley_max_" + std::to_string(j + 1), a.trolley_max(j));
    }
    table.set_bool(i, "limits_ok", verdicts[i].ok());
    table.set_text(i, "limits", verdicts[i].text());
    for (int j = 0; j < 3; ++j)
      table.set(i, "max_tension_" + std::to_string(j + 1), a.max_tension(j));
    for (const auto& f : kRigFields)
      for (int j = 0; j < 3; ++j)
        table.set(i, std::string(f.name) + "_" + std::to_string(j + 1),
                  r.rig.present ? f.value(r.rig, j) : std::nan(""));
  }
  Handle set = table.write(io, file, "summary");
  attr_string(io, set, "columns_doc", kColumnsDoc);
  attr_strings(io, set, "swept_keys", swept_keys);
}

/// /monte_carlo (docs/monte-carlo.md, results-format.md): the sampling parameters, each run's
/// drawn values, and per sweep point the error statistics and the limit probabilities.
void write_monte_carlo(const Io& io, hid_t file, const Study& study,
                       const std::vector<RunRecord>& records) {
  const MonteCarloSpec& mc = study.monte_carlo;
  Handle g = create_group(io, file, "monte_carlo");
  attr_int64(io, g, "seed", static_cast<long long>(mc.seed));
  attr_int64(io, g, "samples", mc.samples);
  attr_int64(io, g, "points", mc.points);
  attr_bool(io, g, "latin_hypercube", mc.latin_hypercube);
  attr_double(io, g, "confidence", mc.confidence);
  attr_string(io, g, "engine",
              "Philox4x32-10, draws keyed on (seed, sample, key); inverse CDFs with AS 241");
  std::vector<std::string> keys, dists;
  for (const auto& k : mc.keys) {
    keys.push_back(k.key);
    const auto& d = k.distribution;
    char buf[256];
    switch (d.kind) {
      case sampling::DistributionKind::uniform:
        std::snprintf(buf, sizeof buf, "uniform(low=%.17g, high=%.17g)", d.low, d.high);
        break;
      case sampling::DistributionKind::normal:
        std::snprintf(buf, sizeof buf, "normal(mean=%.17g, sd=%.17g)", d.mean, d.sd);
        break;
      case sampling::DistributionKind::lognormal:
        std::snprintf(buf, sizeof buf, "lognormal(mean=%.17g, sd=%.17g of ln X)", d.mean, d.sd);
        break;
      case sampling::DistributionKind::truncated_normal:
        std::snprintf(buf, sizeof buf,
                      "truncated_normal(mean=%.17g, sd=%.17g, low=%.17g, high=%.17g)", d.mean, d.sd,
                      d.low, d.high);
        break;
    }
    dists.emplace_back(buf);
  }
  attr_strings(io, g, "keys", keys);
  attr_strings(io, g, "distributions", dists);
  attr_doubles(io, g, "error_quantiles", kErrorQuantiles.data(), {kErrorQuantiles.size()});

  // Each run's draws: /monte_carlo/draws[run, key], and which point and sample it is.
  const std::size_t n = study.runs.size(), nk = mc.keys.size();
  std::vector<double> draws(n * nk);
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t k = 0; k < nk; ++k) draws[i * nk + k] = study.runs[i].draws.at(k);
  write_matrix(io, g, "draws", draws.data(), {n, nk});
  Table runs("the Monte Carlo run table");
  runs.add("id", Field::Kind::str, 16);
  runs.add("point", Field::Kind::i32);
  runs.add("sample", Field::Kind::i32);
  runs.add("invalid", Field::Kind::u8);
  runs.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    runs.set_text(i, "id", study.runs[i].id);
    runs.set_i32(i, "point", study.runs[i].point);
    runs.set_i32(i, "sample", study.runs[i].sample);
    runs.set_bool(i, "invalid", !study.runs[i].invalid.empty());
  }
  runs.write(io, g, "runs");

  std::vector<RunSummary> summaries;
  for (const auto& r : records) summaries.push_back(r.summary);
  const std::vector<PointStatistics> stats = monte_carlo_statistics(study, summaries);
  Table t("the Monte Carlo statistics table");
  t.add("point", Field::Kind::i32);
  std::size_t swept_length = 1;
  for (const auto& ps : stats) {
    std::string text;
    for (const auto& [k, v] : ps.swept) text += (text.empty() ? "" : " ") + k + "=" + v;
    swept_length = std::max(swept_length, text.size());
  }
  t.add("swept", Field::Kind::str, swept_length);
  t.add("samples", Field::Kind::i32);
  t.add("invalid", Field::Kind::i32);
  t.add("ok", Field::Kind::i32);
  t.add("failed", Field::Kind::i32);
  const char* qnames[] = {"q05", "q25", "q50", "q75", "q95"};
  if (!stats.empty()) {
    for (const auto& e : stats[0].errors) {
      t.add(e.name + "_mean", Field::Kind::f64);
      for (const char* q : qnames) t.add(e.name + "_" + q, Field::Kind::f64);
      t.add(e.name + "_max", Field::Kind::f64);
    }
    for (const auto& l : stats[0].limits) {
      t.add(l.name + "_broken", Field::Kind::i32);
      t.add(l.name + "_runs", Field::Kind::i32);
      t.add(l.name + "_fraction", Field::Kind::f64);
      t.add(l.name + "_wilson_lower", Field::Kind::f64);
      t.add(l.name + "_wilson_upper", Field::Kind::f64);
      t.add(l.name + "_cp_lower", Field::Kind::f64);
      t.add(l.name + "_cp_upper", Field::Kind::f64);
    }
  }
  t.resize(stats.size());
  for (std::size_t i = 0; i < stats.size(); ++i) {
    const PointStatistics& ps = stats[i];
    std::string text;
    for (const auto& [k, v] : ps.swept) text += (text.empty() ? "" : " ") + k + "=" + v;
    t.set_i32(i, "point", ps.point);
    t.set_text(i, "swept", text);
    t.set_i32(i, "samples", ps.samples);
    t.set_i32(i, "invalid", ps.invalid);
    t.set_i32(i, "ok", ps.ok);
    t.set_i32(i, "failed", ps.failed);
    for (const auto& e : ps.errors) {
      t.set(i, e.name + "_mean", e.mean);
      for (std::size_t q = 0; q < kErrorQuantiles.size(); ++q)
        t.set(i, e.name + "_" + qnames[q], e.quantiles[q]);
      t.set(i, e.name + "_max", e.max);
    }
    for (const auto& l : ps.limits) {
      t.set_i32(i, l.name + "_broken", l.broken);
      t.set_i32(i, l.name + "_runs", l.runs);
      t.set(i, l.name + "_fraction", l.fraction);
      t.set(i, l.name + "_wilson_lower", l.wilson.lower);
      t.set(i, l.name + "_wilson_upper", l.wilson.upper);
      t.set(i, l.name + "_cp_lower", l.clopper_pearson.lower);
      t.set(i, l.name + "_cp_upper", l.clopper_pearson.upper);
    }
  }
  Handle set = t.write(io, g, "statistics");
  attr_string(io, set, "columns_doc",
              "One row per sweep point. <error>_mean/_qNN/_max over the point's runs that "
              "finished ok (qNN: the NN % quantile, type 7); <limit>_broken of <limit>_runs "
              "simulated runs (invalid draws excluded), _fraction, and the Wilson and "
              "Clopper-Pearson intervals at the group's 'confidence'. Limits: slack (a wire "
              "would push), stop (a trolley left its travel), pitch_guard.");
}

std::string fnv1a_hex(const std::string& text) {
  // FNV-1a, 64 bit: h = (h xor byte) * 1099511628211, from 14695981039346656037.
  std::uint64_t h = 14695981039346656037ull;
  for (unsigned char c : text) {
    h ^= c;
    h *= 1099511628211ull;
  }
  char out[17];
  std::snprintf(out, sizeof out, "%016llx", static_cast<unsigned long long>(h));
  return out;
}

std::string utc_now_iso8601() {
  const std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char out[32];
  std::strftime(out, sizeof out, "%Y-%m-%dT%H:%M:%SZ", &utc);
  return out;
}

}  // namespace

Provenance make_provenance(const Study& study, const std::string& command_line) {
  Provenance p;
  p.study_path = study.path;
  p.study_text = study.text;
  p.study_hash = fnv1a_hex(study.text);
  p.engine_version = kVersion;
  p.git_revision = kGitRevision;
  p.created = utc_now_iso8601();
  p.command_line = command_line;
  return p;
}

namespace {

/// The run file's objects (provenance, /runs/<id> with its attributes, parameters, series and
/// events) in an open PATH.part; returns the run's id.
std::string write_run_objects(PartFile& part, const std::string& path, const RunSpec& spec,
                              const RunResult& result, const Provenance& provenance) {
  RunSummary summary = result.summary;
  if (summary.id.empty()) summary.id = spec.id;
  if (!spec.id.empty() && summary.id != spec.id)
    throw std::runtime_error("results file '" + path + "': the result of run '" + summary.id +
                             "' was given with the spec of run '" + spec.id + "'");
  if (summary.id.empty() || summary.id.find('/') != std::string::npos || summary.id == "." ||
      summary.id == "..")
    throw std::runtime_error("results file '" + path + "': invalid run id '" + summary.id + "'");
  const Io& io = part.io();
  write_provenance(io, part.file(), provenance, kRunFormat, 1);
  Handle runs = create_group(io, part.file(), "runs");
  Handle run = create_group(io, runs, summary.id);
  write_run_attributes(io, run, spec, summary);
  write_parameters(io, run, spec);
  Handle series = create_group(io, run, "series");
  std::set<std::string> names;
  for (const auto& channel : result.series) {
    if (!names.insert(channel.name).second)
      throw std::runtime_error("results file '" + io.file() + "': two channels named '" +
                               channel.name + "'");
    write_channel(io, series, channel);
  }
  write_events(io, run, summary.events);
  return summary.id;
}

}  // namespace

void write_run_file(const std::string& path, const RunSpec& spec, const RunResult& result,
                    const Provenance& provenance) {
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  ErrorPrintingOff quiet;
  PartFile part(path);
  write_run_objects(part, path, spec, result, provenance);
  part.commit();
}

void commit_run_files(const std::vector<std::string>& paths,
                      const std::function<void(std::size_t)>& renamed) {
  // Every file's writeback is started first, so that the journal commit of the first fdatasync
  // carries the others' blocks too (ext4, data=ordered) and the later ones find little to do.
  std::vector<int> fds(paths.size(), -1);
  for (std::size_t i = 0; i < paths.size(); ++i) {
    fds[i] = ::open((paths[i] + ".part").c_str(), O_RDONLY | O_CLOEXEC);
    if (fds[i] >= 0) ::sync_file_range(fds[i], 0, 0, SYNC_FILE_RANGE_WRITE);
  }
  // Best effort, as PartFile::commit: the rename is what makes the file visible.
  for (int fd : fds)
    if (fd >= 0) {
      ::fdatasync(fd);
      ::close(fd);
    }
  std::set<std::string> dirs;
  // The renames done are made durable also when a later one (or `renamed`) throws.
  const auto sync_dirs = [&] {
    for (const auto& dir : dirs) PartFile::sync_path(dir, O_RDONLY | O_DIRECTORY);
  };
  try {
    for (std::size_t i = 0; i < paths.size(); ++i) {
      const std::string& path = paths[i];
      const std::string part = path + ".part";
      if (std::rename(part.c_str(), path.c_str()) != 0)
        throw std::runtime_error("results file '" + part + "': cannot rename it to '" + path +
                                 "': " + std::strerror(errno));
      dirs.insert(PartFile::directory_of(path));
      if (renamed) renamed(i);
    }
  } catch (...) {
    sync_dirs();
    throw;
  }
  sync_dirs();
}

void start_writeback(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return;
  ::sync_file_range(fd, 0, 0, SYNC_FILE_RANGE_WRITE);
  ::close(fd);
}

StudyFileContents read_study_file(const std::string& path) {
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  ErrorPrintingOff quiet;
  const Io io(path);
  Handle file = open_file(io);
  StudyFileContents out;
  for (auto [field, name] :
       {std::pair{&out.provenance.study_path, "study_path"},
        std::pair{&out.provenance.study_text, "study_text"},
        std::pair{&out.provenance.study_hash, "study_hash"},
        std::pair{&out.provenance.engine_version, "engine_version"},
        std::pair{&out.provenance.git_revision, "git_revision"},
        std::pair{&out.provenance.created, "created"},
        std::pair{&out.provenance.command_line, "command_line"}, std::pair{&out.format, "format"}})
    *field = read_string(io, file, name);
  Handle runs = open_group(io, file, "runs");
  H5G_info_t info;
  io.check(H5Gget_info(runs, &info), "listing /runs");
  std::vector<RunRecord> records;
  for (hsize_t k = 0; k < info.nlinks; ++k)
    records.push_back(read_run_group(io, file, runs, run_name(io, runs, k), false));
  std::sort(records.begin(), records.end(),
            [](const RunRecord& a, const RunRecord& b) { return a.index < b.index; });
  for (auto& r : records) {
    out.runs.push_back(std::move(r.summary));
    out.swept.push_back(std::move(r.swept));
  }
  return out;
}

const char* run_file_format() { return kRunFormat; }

RunSummary read_run_summary(const std::string& path) {
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  ErrorPrintingOff quiet;
  const Io io(path);
  Handle file = open_file(io);
  // A run file of another format (an older build's work directory) is not this build's run:
  // resuming would mix formats in one study file.
  const std::string format = read_string(io, file, "format");
  if (format != kRunFormat) throw RunFormatError(path, format);
  return read_run_record(io, file, true).summary;
}

// The study file being assembled: open as OUTPUT.part while runs arrive, committed by finish().
struct StudyFileAssembler::Impl {
  Impl(const std::string& output, const Provenance& p) : part(output), provenance(p) {
    runs = create_group(part.io(), part.file(), "runs");
  }
  PartFile part;
  Provenance provenance;
  Handle runs;
  std::vector<RunRecord> records;
  std::set<std::string> ids;
};

StudyFileAssembler::StudyFileAssembler(const std::string& output, const Provenance& provenance) {
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  ErrorPrintingOff quiet;
  impl_ = std::make_unique<Impl>(output, provenance);
}

StudyFileAssembler::~StudyFileAssembler() {
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  ErrorPrintingOff quiet;
  impl_.reset();  // not finished: the .part file is removed
}

namespace {

/// Copies /runs/<id> of the open run file `src` (its record `rec`, read from it) into the study
/// file; `src_bytes` is its size, for the reservation.
void copy_run_group(StudyFileAssembler::Impl& m, const Io& src_io, hid_t src, RunRecord&& rec,
                    std::uint64_t src_bytes) {
  const Io& io = m.part.io();
  if (!m.provenance.study_hash.empty() && !rec.study_hash.empty() &&
      rec.study_hash != m.provenance.study_hash)
    throw std::runtime_error("results file '" + src_io.file() +
                             "': written for another study (hash " + rec.study_hash +
                             ", this study's is " + m.provenance.study_hash + ")");
  if (!m.ids.insert(rec.summary.id).second)
    throw std::runtime_error("results file '" + src_io.file() + "': run '" + rec.summary.id +
                             "' is already in the study file");
  const std::string source = "/runs/" + rec.summary.id;
  m.part.reserve(2 * src_bytes + (64u << 10), "run '" + rec.summary.id + "'");
  io.check(H5Ocopy(src, source.c_str(), m.runs, rec.summary.id.c_str(), H5P_DEFAULT, H5P_DEFAULT),
           "copying run '" + rec.summary.id + "' from '" + src_io.file() + "'");
  m.records.push_back(std::move(rec));
}

}  // namespace

void StudyFileAssembler::add_run(const std::string& path) {
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  ErrorPrintingOff quiet;
  const Io src_io(path);
  Handle src = open_file(src_io);
  RunRecord rec = read_run_record(src_io, src, false);
  struct stat st {};
  const std::uint64_t src_size =
      ::stat(path.c_str(), &st) == 0 ? static_cast<std::uint64_t>(st.st_size) : 0;
  copy_run_group(*impl_, src_io, src, std::move(rec), src_size);
}

void StudyFileAssembler::write_run(const std::string& path, const RunSpec& spec,
                                   const RunResult& result, bool& run_file_written) {
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  ErrorPrintingOff quiet;
  run_file_written = false;
  PartFile part(path);
  write_run_objects(part, path, spec, result, impl_->provenance);
  // The record as a reader of the run file gets it (the same reader as add_run's), and the
  // group copied from the file still open: no second open of the run file.
  RunRecord rec = read_run_record(part.io(), part.file(), false);
  hsize_t bytes = 0;
  part.io().check(H5Fget_filesize(part.file(), &bytes), "reading the file's size");
  std::string copy_error;
  try {
    copy_run_group(*impl_, part.io(), part.file(), std::move(rec), bytes);
  } catch (const std::exception& e) {
    copy_error = e.what();  // the run file is still closed and kept: nothing computed is lost
  }
  part.close_unrenamed();
  run_file_written = true;
  if (!copy_error.empty()) throw std::runtime_error(copy_error);
}

void StudyFileAssembler::finish(const Study& study) {
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  ErrorPrintingOff quiet;
  Impl& m = *impl_;
  // The summary lists the runs in the study's order, whatever order they arrived in.
  std::map<std::string, std::size_t> order;
  for (std::size_t i = 0; i < study.runs.size(); ++i) order[study.runs[i].id] = i;
  std::stable_sort(m.records.begin(), m.records.end(), [&](const RunRecord& x, const RunRecord& y) {
    const auto ix = order.find(x.summary.id), iy = order.find(y.summary.id);
    const std::size_t a = ix == order.end() ? order.size() : ix->second;
    const std::size_t b = iy == order.end() ? order.size() : iy->second;
    return a < b;
  });
  // Columns of the swept keys: the study's axes in order, then any other key a run file has.
  std::vector<std::string> keys = study.swept_keys;
  for (const auto& rec : m.records)
    for (const auto& kv : rec.swept)
      if (std::find(keys.begin(), keys.end(), kv.first) == keys.end()) keys.push_back(kv.first);
  const Io& io = m.part.io();
  m.runs = Handle();
  m.part.reserve(static_cast<std::uint64_t>(m.records.size()) * (16u << 10) + (1u << 20),
                 "the summary");
  // The physical-limits verdict of every run, on the rails it ran on, and the study's report.
  std::vector<LimitsVerdict> verdicts;
  std::vector<std::string> ids;
  for (const auto& rec : m.records) {
    const auto it = order.find(rec.summary.id);
    verdicts.push_back(
        it == order.end() ? LimitsVerdict{}
                          : physical_limits(study.runs[it->second].scenario.geometry, rec.summary));
    ids.push_back(rec.summary.id);
  }
  write_summary(io, m.part.file(), keys, m.records, verdicts);
  std::string report;
  for (const std::string& line : limits_report(ids, verdicts, static_cast<int>(study.runs.size())))
    report += line + "\n";
  attr_string(io, m.part.file(), "limits_report", report);
  if (study.monte_carlo.enabled && m.records.size() == study.runs.size())
    write_monte_carlo(io, m.part.file(), study, m.records);
  write_provenance(io, m.part.file(), m.provenance, kStudyFormat,
                   static_cast<long long>(m.records.size()));
  m.part.commit();
}

void assemble_study_file(const std::string& output, const Study& study,
                         const std::vector<std::string>& run_files, const Provenance& provenance) {
  StudyFileAssembler assembler(output, provenance);
  for (const auto& path : run_files) assembler.add_run(path);
  assembler.finish(study);
}

// ---------------------------------------------------------------------------------------------
// ReportFile

struct ReportFile::Impl {
  explicit Impl(const std::string& path) : part(path) {}
  PartFile part;
  std::map<std::string, Handle> groups;
  hid_t group(const std::string& name) {
    if (name.empty()) return part.file();
    if (const auto it = groups.find(name); it != groups.end()) return it->second;
    return groups.emplace(name, create_group(part.io(), part.file(), name)).first->second;
  }
};

ReportFile::ReportFile(const std::string& path) {
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  ErrorPrintingOff quiet;
  impl_ = std::make_unique<Impl>(path);
}

ReportFile::~ReportFile() {
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  ErrorPrintingOff quiet;
  impl_.reset();
}

void ReportFile::attribute(const std::string& group, const std::string& name,
                           const std::string& value) {
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  ErrorPrintingOff quiet;
  attr_string(impl_->part.io(), impl_->group(group), name.c_str(), value);
}

void ReportFile::attribute(const std::string& group, const std::string& name, double value) {
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  ErrorPrintingOff quiet;
  attr_double(impl_->part.io(), impl_->group(group), name.c_str(), value);
}

void ReportFile::reals(const std::string& group, const std::string& name,
                       const std::vector<double>& v) {
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  ErrorPrintingOff quiet;
  const double none = 0.0;
  write_matrix(impl_->part.io(), impl_->group(group), name.c_str(), v.empty() ? &none : v.data(),
               {v.size()});
}

void ReportFile::strings(const std::string& group, const std::string& name,
                         const std::vector<std::string>& v) {
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  ErrorPrintingOff quiet;
  const Io& io = impl_->part.io();
  const hid_t loc = impl_->group(group);
  const std::string what = "dataset '" + name + "'";
  Handle type = string_type(io);
  Handle space = simple_space(io, {v.size()});
  Handle set =
      io.own(H5Dcreate2(loc, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
             H5Dclose, "creating " + what);
  std::vector<const char*> texts;
  for (const auto& s : v) texts.push_back(s.c_str());
  if (!texts.empty())
    io.check(H5Dwrite(set, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, texts.data()), "writing " + what);
}

void ReportFile::commit() {
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  ErrorPrintingOff quiet;
  impl_->groups.clear();
  impl_->part.commit();
}

}  // namespace wiresim

// ---------------------------------------------------------------------------------------------
// Reading a whole file back: /summary as CSV, and the check that every object is readable
// (`wiresim inspect --csv`, `--verify`; docs/results-format.md). Self-contained: they read any
// compound /summary and any tree of groups, datasets and attributes, so new columns and
// channels need nothing here.

namespace wiresim {
namespace {

/// The message of the innermost function on HDF5's error stack, where the error was found
/// ("H5Z__filter_deflate: inflate() failed"), then the stack cleared; "" when empty.
std::string root_cause() {
  std::string detail;
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_UPWARD, innermost_error, &detail);
  H5Eclear2(H5E_DEFAULT);
  return detail;
}

/// Whether values of `type` own heap memory after H5Dread/H5Aread (variable-length data).
bool has_variable_data(hid_t type) {
  switch (H5Tget_class(type)) {
    case H5T_VLEN:
      return true;
    case H5T_STRING:
      return H5Tis_variable_str(type) > 0;
    case H5T_COMPOUND: {
      const int n = H5Tget_nmembers(type);
      for (int i = 0; i < n; ++i) {
        const hid_t member = H5Tget_member_type(type, static_cast<unsigned>(i));
        if (member < 0) return true;  // unknown: reclaim to be safe
        const bool v = has_variable_data(member);
        H5Tclose(member);
        if (v) return true;
      }
      return false;
    }
    case H5T_ARRAY: {
      const hid_t super = H5Tget_super(type);
      if (super < 0) return true;
      const bool v = has_variable_data(super);
      H5Tclose(super);
      return v;
    }
    default:
      return false;
  }
}

/// One CSV field (RFC 4180): quoted when it holds a comma, a quote or a line break.
std::string csv_field(std::string_view text) {
  if (text.find_first_of(",\"\r\n") == std::string_view::npos) return std::string(text);
  std::string out = "\"";
  for (char c : text) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + '"';
}

std::string csv_number(double v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

/// Reads every element of an open attribute (converted to its native type) and frees it.
void read_whole_attribute(const Io& io, hid_t attr, const std::string& what) {
  Handle type = io.own(H5Aget_type(attr), H5Tclose, what);
  Handle native = io.own(H5Tget_native_type(type, H5T_DIR_ASCEND), H5Tclose, what);
  Handle space = io.own(H5Aget_space(attr), H5Sclose, what);
  const hssize_t n = H5Sget_simple_extent_npoints(space);
  const std::size_t size = H5Tget_size(native);
  if (n < 0 || size == 0) io.fail(what);
  if (n == 0) return;
  std::vector<unsigned char> buffer(static_cast<std::size_t>(n) * size);
  io.check(H5Aread(attr, native, buffer.data()), what);
  if (has_variable_data(native))
    io.check(H5Dvlen_reclaim(native, space, H5P_DEFAULT, buffer.data()), what);
}

/// Reads every element of an open dataset, in blocks of rows along the first dimension so
/// that a large dataset needs little memory; returns the bytes read. A block that cannot be
/// read (a corrupted chunk) is recorded and the next one tried.
unsigned long long read_whole_dataset(const Io& io, hid_t set, const std::string& path,
                                      std::vector<std::string>& problems) {
  const std::string what = "reading dataset '" + path + "'";
  Handle type = io.own(H5Dget_type(set), H5Tclose, what);
  Handle native = io.own(H5Tget_native_type(type, H5T_DIR_ASCEND), H5Tclose, what);
  Handle space = io.own(H5Dget_space(set), H5Sclose, what);
  const int rank = H5Sget_simple_extent_ndims(space);
  if (rank < 0) io.fail(what);
  const std::size_t size = H5Tget_size(native);
  if (size == 0) io.fail(what);
  const bool variable = has_variable_data(native);
  std::vector<hsize_t> dims(static_cast<std::size_t>(rank));
  if (rank > 0 && H5Sget_simple_extent_dims(space, dims.data(), nullptr) < 0) io.fail(what);
  if (rank == 0) {  // a scalar
    std::vector<unsigned char> buffer(size);
    io.check(H5Dread(set, native, H5S_ALL, H5S_ALL, H5P_DEFAULT, buffer.data()), what);
    if (variable) io.check(H5Dvlen_reclaim(native, space, H5P_DEFAULT, buffer.data()), what);
    return size;
  }
  hsize_t row_elements = 1;
  for (int d = 1; d < rank; ++d) row_elements *= dims[static_cast<std::size_t>(d)];
  const std::size_t row_bytes = std::max<std::size_t>(1, row_elements * size);
  constexpr std::size_t kBlockBytes = std::size_t{8} << 20;
  const hsize_t block_rows = std::max<hsize_t>(1, kBlockBytes / row_bytes);
  unsigned long long bytes = 0;
  std::vector<unsigned char> buffer;
  for (hsize_t first = 0; first < dims[0]; first += block_rows) {
    const hsize_t rows = std::min(block_rows, dims[0] - first);
    std::vector<hsize_t> start(dims.size(), 0), count = dims;
    start[0] = first;
    count[0] = rows;
    io.check(
        H5Sselect_hyperslab(space, H5S_SELECT_SET, start.data(), nullptr, count.data(), nullptr),
        what);
    Handle memory = simple_space(io, count);
    buffer.assign(static_cast<std::size_t>(rows) * row_bytes, 0);
    if (H5Dread(set, native, memory, space, H5P_DEFAULT, buffer.data()) < 0) {
      const std::string detail = root_cause();
      problems.push_back(path + ": rows " + std::to_string(first) + "-" +
                         std::to_string(first + rows - 1) + " cannot be read" +
                         (detail.empty() ? "" : " (HDF5: " + detail + ")"));
      continue;
    }
    if (variable) io.check(H5Dvlen_reclaim(native, memory, H5P_DEFAULT, buffer.data()), what);
    bytes += buffer.size();
  }
  return bytes;
}

struct Verifier {
  const Io& io;
  FileCheck& check;

  static herr_t on_attribute(hid_t loc, const char* name, const H5A_info_t*, void* data) {
    auto* self = static_cast<Verifier*>(data);
    self->attribute(loc, name);
    return 0;  // go on with the next attribute whatever happened
  }

  void attribute(hid_t loc, const char* name) {
    ++check.attributes;
    const std::string where = object_path(loc) + "@" + name;
    try {
      Handle attr =
          io.own(H5Aopen(loc, name, H5P_DEFAULT), H5Aclose, "opening attribute '" + where + "'");
      read_whole_attribute(io, attr, "reading attribute '" + where + "'");
    } catch (const std::runtime_error& e) {
      check.problems.push_back(where + ": " + e.what());
    }
  }

  std::string object_path(hid_t obj) const {
    const ssize_t n = H5Iget_name(obj, nullptr, 0);
    if (n <= 0) return "?";
    std::string name(static_cast<std::size_t>(n) + 1, '\0');
    H5Iget_name(obj, name.data(), name.size());
    name.resize(static_cast<std::size_t>(n));
    return name;
  }

  void attributes_of(hid_t obj, const std::string& path) {
    hsize_t index = 0;
    if (H5Aiterate2(obj, H5_INDEX_NAME, H5_ITER_INC, &index, on_attribute, this) < 0)
      check.problems.push_back(path + ": its attributes cannot be listed (HDF5: " + root_cause() +
                               ")");
  }

  void group(hid_t g, const std::string& path) {
    attributes_of(g, path);
    H5G_info_t info;
    if (H5Gget_info(g, &info) < 0) {
      check.problems.push_back(path + ": cannot be listed (HDF5: " + root_cause() + ")");
      return;
    }
    for (hsize_t k = 0; k < info.nlinks; ++k) {
      std::string name;
      try {
        name = run_name(io, g, k);
      } catch (const std::runtime_error& e) {
        check.problems.push_back(path + ": entry " + std::to_string(k) + ": " + e.what());
        continue;
      }
      const std::string child = (path == "/" ? "/" : path + "/") + name;
      const hid_t id = H5Oopen(g, name.c_str(), H5P_DEFAULT);
      if (id < 0) {
        check.problems.push_back(child + ": cannot be opened (HDF5: " + root_cause() + ")");
        continue;
      }
      Handle obj(id, H5Oclose);
      switch (H5Iget_type(obj)) {
        case H5I_GROUP:
          group(obj, child);
          break;
        case H5I_DATASET:
          ++check.datasets;
          attributes_of(obj, child);
          try {
            check.bytes += read_whole_dataset(io, obj, child, check.problems);
          } catch (const std::runtime_error& e) {
            check.problems.push_back(child + ": " + e.what());
          }
          break;
        default:
          attributes_of(obj, child);
          break;  // a named datatype
      }
    }
  }
};

}  // namespace

FileCheck verify_results_file(const std::string& path) {
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  ErrorPrintingOff quiet;
  const Io io(path);
  Handle file = open_file(io);
  FileCheck check;
  Verifier verifier{io, check};
  Handle root = open_group(io, file, "/");
  verifier.group(root, "/");
  // A study file's counts agree: run_count = the run groups = the rows of /summary.
  if (H5Aexists(file, "run_count") > 0 && H5Lexists(file, "runs", H5P_DEFAULT) > 0) {
    try {
      const long long count = read_int64(io, file, "run_count");
      Handle runs = open_group(io, file, "runs");
      H5G_info_t info;
      io.check(H5Gget_info(runs, &info), "listing /runs");
      if (static_cast<long long>(info.nlinks) != count)
        check.problems.push_back("/runs holds " + std::to_string(info.nlinks) +
                                 " runs, but run_count says " + std::to_string(count));
      if (H5Lexists(file, "summary", H5P_DEFAULT) > 0) {
        Handle set = io.own(H5Dopen2(file, "summary", H5P_DEFAULT), H5Dclose, "opening /summary");
        Handle space = io.own(H5Dget_space(set), H5Sclose, "reading the shape of /summary");
        const hssize_t rows = H5Sget_simple_extent_npoints(space);
        if (rows != count)
          check.problems.push_back("/summary has " + std::to_string(rows) +
                                   " rows, but run_count says " + std::to_string(count));
      }
    } catch (const std::runtime_error& e) {
      check.problems.push_back(e.what());
    }
  }
  H5Eclear2(H5E_DEFAULT);
  return check;
}

std::string summary_csv(const std::string& path) {
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  ErrorPrintingOff quiet;
  const Io io(path);
  Handle file = open_file(io);
  if (H5Lexists(file, "summary", H5P_DEFAULT) <= 0)
    throw std::runtime_error("results file '" + path +
                             "': no /summary table (a run file, or not a wiresim study file)");
  Handle set = io.own(H5Dopen2(file, "summary", H5P_DEFAULT), H5Dclose, "opening /summary");
  Handle type = io.own(H5Dget_type(set), H5Tclose, "reading the type of /summary");
  if (H5Tget_class(type) != H5T_COMPOUND)
    throw std::runtime_error("results file '" + path + "': /summary is not a table");
  Handle native =
      io.own(H5Tget_native_type(type, H5T_DIR_ASCEND), H5Tclose, "reading the type of /summary");
  Handle space = io.own(H5Dget_space(set), H5Sclose, "reading the shape of /summary");
  const hssize_t rows = H5Sget_simple_extent_npoints(space);
  const std::size_t row_size = H5Tget_size(native);
  const int columns = H5Tget_nmembers(native);
  if (rows < 0 || row_size == 0 || columns < 0) io.fail("reading the shape of /summary");

  struct Column {
    std::string name;
    H5T_class_t cls;
    std::size_t offset, size;
    H5T_sign_t sign;
    bool variable;
  };
  std::vector<Column> cols;
  std::string out;
  for (int c = 0; c < columns; ++c) {
    const auto u = static_cast<unsigned>(c);
    char* name = H5Tget_member_name(native, u);
    if (name == nullptr) io.fail("reading the column names of /summary");
    Column col{name, H5T_NO_CLASS, H5Tget_member_offset(native, u), 0, H5T_SGN_NONE, false};
    H5free_memory(name);
    Handle member = io.own(H5Tget_member_type(native, u), H5Tclose,
                           "reading column '" + col.name + "' of /summary");
    col.cls = H5Tget_class(member);
    col.size = H5Tget_size(member);
    if (col.cls == H5T_INTEGER) col.sign = H5Tget_sign(member);
    if (col.cls == H5T_STRING) col.variable = H5Tis_variable_str(member) > 0;
    if (c > 0) out += ',';
    out += csv_field(col.name);
    cols.push_back(std::move(col));
  }
  out += "\r\n";
  std::vector<unsigned char> buffer(static_cast<std::size_t>(rows) * row_size);
  if (rows > 0) {
    io.check(H5Dread(set, native, H5S_ALL, H5S_ALL, H5P_DEFAULT, buffer.data()),
             "reading /summary");
  }
  for (hssize_t r = 0; r < rows; ++r) {
    const unsigned char* row = buffer.data() + static_cast<std::size_t>(r) * row_size;
    for (std::size_t c = 0; c < cols.size(); ++c) {
      const Column& col = cols[c];
      const unsigned char* p = row + col.offset;
      std::string field;
      if (col.cls == H5T_FLOAT && col.size == sizeof(double)) {
        double v;
        std::memcpy(&v, p, sizeof v);
        field = csv_number(v);
      } else if (col.cls == H5T_FLOAT && col.size == sizeof(float)) {
        float v;
        std::memcpy(&v, p, sizeof v);
        field = csv_number(v);
      } else if (col.cls == H5T_INTEGER && col.size <= 8) {
        if (col.sign == H5T_SGN_NONE) {
          unsigned long long v = 0;
          if (col.size == 1)
            v = *p;
          else if (col.size == 2) {
            std::uint16_t x;
            std::memcpy(&x, p, 2);
            v = x;
          } else if (col.size == 4) {
            std::uint32_t x;
            std::memcpy(&x, p, 4);
            v = x;
          } else {
            std::uint64_t x;
            std::memcpy(&x, p, 8);
            v = x;
          }
          field = std::to_string(v);
        } else {
          long long v = 0;
          if (col.size == 1)
            v = static_cast<std::int8_t>(*p);
          else if (col.size == 2) {
            std::int16_t x;
            std::memcpy(&x, p, 2);
            v = x;
          } else if (col.size == 4) {
            std::int32_t x;
            std::memcpy(&x, p, 4);
            v = x;
          } else {
            std::int64_t x;
            std::memcpy(&x, p, 8);
            v = x;
          }
          field = std::to_string(v);
        }
      } else if (col.cls == H5T_STRING && col.variable) {
        const char* s = nullptr;
        std::memcpy(&s, p, sizeof s);
        field = csv_field(s ? s : "");
      } else if (col.cls == H5T_STRING) {
        const char* s = reinterpret_cast<const char*>(p);
        field = csv_field(std::string_view(s, strnlen(s, col.size)));
      } else {
        throw std::runtime_error("results file '" + path + "': column '" + col.name +
                                 "' of /summary has a type CSV cannot show");
      }
      if (c > 0) out += ',';
      out += field;
    }
    out += "\r\n";
  }
  if (rows > 0 && has_variable_data(native))
    io.check(H5Dvlen_reclaim(native, space, H5P_DEFAULT, buffer.data()), "reading /summary");
  return out;
}

}  // namespace wiresim
