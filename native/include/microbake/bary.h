// microbake/bary.h - the .bary container (version 100): structs, validation, serialization.
//
// Normative description: ../shared/spec/bary.md. Everything here works on caller-owned
// memory; nothing reads or writes files.
//
//   validate()   reads a file image of any content - hostile input included - without ever
//                reading outside [data, data + size), reports every problem it finds with a
//                stable ProblemCode, and fills a FileLayout that locates each standard
//                property's info struct and payload.
//   serialize()  writes properties into a byte-deterministic file image: standard
//                properties in canonical order (kCanonicalOrder), unknown ones after them
//                in the order given, every padding byte zero.
//
// All multi-byte fields are little-endian; the structs below mirror the file layout on a
// little-endian host (static_asserts pin their sizes). Read them out of a buffer with
// memcpy: file offsets are only 4-byte aligned.
#pragma once

#include <cstddef>
#include <cstdint>

namespace microbake::bary {

// ---- file structs -------------------------------------------------------------------------
struct Uuid {
  uint32_t words[4];  // stored as four little-endian u32, not in RFC 4122 byte order
};

struct Header {
  uint8_t magic[16];  // AB 'BARY 00100' BB 0D 0A 1A 0A
  uint64_t total_byte_size;
  uint64_t property_info_offset;  // must be 40
  uint64_t property_info_length;  // 64 * property count
};

struct PropertyInfo {
  Uuid id;
  uint64_t byte_offset;
  uint64_t byte_length;
  uint32_t supercompression_scheme;  // 0 only
  uint32_t padding;
  uint64_t uncompressed_byte_length;
  uint64_t supercompression_global_offset;
  uint64_t supercompression_global_length;
};

struct ValuesInfo {
  uint32_t value_format;
  uint32_t value_layout;
  uint32_t value_frequency;
  uint32_t value_count;
  uint32_t value_byte_size;
  uint32_t value_byte_alignment;
};

struct Group {
  uint32_t triangle_first;
  uint32_t triangle_count;
  uint32_t value_first;
  uint32_t value_count;
  uint32_t min_subdiv_level;
  uint32_t max_subdiv_level;
  float float_bias[4];
  float float_scale[4];
};

struct Triangle {
  uint32_t values_offset;  // elements (uncompressed) or bytes (compressed, packed) from the group's value_first
  uint16_t subdiv_level;
  uint16_t block_format;  // 0 for uncompressed
};

// Info struct of TriangleMinMaxs, UncompressedMips and the mesh properties ("Info16").
struct ElementInfo {
  uint32_t element_format;
  uint32_t element_count;
  uint32_t element_byte_size;
  uint32_t element_byte_alignment;
};

struct HistogramEntry {
  uint32_t count;
  uint32_t subdiv_level;
  uint32_t block_format;
};

struct GroupHistogramRange {
  uint32_t entry_first;
  uint32_t entry_count;
};

struct MeshGroup {
  uint32_t triangle_first;
  uint32_t triangle_count;
  uint32_t vertex_first;
  uint32_t vertex_count;
};

struct TriangleUncompressedMip {
  uint32_t mip_offset;
  uint32_t subdiv_level;
};

struct GroupUncompressedMip {
  uint32_t mip_first;
  uint32_t mip_count;
};

static_assert(sizeof(Uuid) == 16 && sizeof(Header) == 40 && sizeof(PropertyInfo) == 64);
static_assert(sizeof(ValuesInfo) == 24 && sizeof(Group) == 56 && sizeof(Triangle) == 8);
static_assert(sizeof(ElementInfo) == 16 && sizeof(HistogramEntry) == 12);
static_assert(sizeof(GroupHistogramRange) == 8 && sizeof(MeshGroup) == 16);
static_assert(sizeof(TriangleUncompressedMip) == 8 && sizeof(GroupUncompressedMip) == 8);

inline constexpr uint8_t kMagic[16] = {0xAB, 'B', 'A', 'R',  'Y',  ' ',  '0',  '0',
                                       '1',  '0', '0', 0xBB, 0x0D, 0x0A, 0x1A, 0x0A};

// ---- enums --------------------------------------------------------------------------------
enum class ValueLayout : uint32_t { Undefined = 0, UMajor = 1, BirdCurve = 2 };
enum class ValueFrequency : uint32_t { Undefined = 0, PerVertex = 1, PerTriangle = 2 };

// VkFormat numbers.
enum class Format : uint32_t {
  Undefined = 0,
  R8_unorm = 9,
  R8_uint = 13,
  R16_unorm = 70,
  R16_uint = 74,
  R16_sint = 75,
  RG16_sfloat = 83,
  RGB16_sfloat = 90,
  RGBA16_sfloat = 97,
  R32_uint = 98,
  R32_sint = 99,
  R32_sfloat = 100,
  RG32_sfloat = 103,
  RGB32_sfloat = 106,
  RGBA32_sfloat = 109,
  OpaC1_rx_uint_block = 1000396000,
  DispC1_r11_unorm_block = 1000397000,
  R11_unorm_pack16 = 1000397001,
  R11_unorm_packed_align32 = 1000397002,
};

enum class BlockFormatDispC1 : uint16_t { Lvl3Pack512 = 1, Lvl4Pack1024 = 2, Lvl5Pack1024 = 3 };
enum class BlockFormatOpaC1 : uint16_t { R1UintX8 = 1, R2UintX4 = 2 };

// ---- standard properties ------------------------------------------------------------------
enum class StdProperty : uint32_t {
  Values,
  Groups,
  Triangles,
  TriangleMinMaxs,
  TriangleUncompressedMips,
  UncompressedMips,
  GroupUncompressedMips,
  HistogramEntries,
  GroupHistograms,
  MeshGroups,
  MeshHistogramEntries,
  MeshGroupHistograms,
  MeshDisplacementDirections,
  MeshDisplacementDirectionBounds,
  MeshTriangleMappings,
  MeshTriangleFlags,
  MeshPositions,
  MeshTriangleIndices,
};
inline constexpr uint32_t kStdPropertyCount = 18;

// Indexed by StdProperty.
inline constexpr Uuid kStdPropertyIds[kStdPropertyCount] = {
    {{0xb44daa04, 0xc9e044d5, 0x9a944de0, 0xcfd8fe35}},  // Values
    {{0x39ee40d0, 0x9dc44517, 0x8e5ab15d, 0xb09c74bc}},  // Groups
    {{0x00458e68, 0xee59426c, 0xb3bf1b7f, 0x749deb8e}},  // Triangles
    {{0x23010706, 0x56744eb7, 0x8c0d6ced, 0x5138d2f9}},  // TriangleMinMaxs
    {{0xd8b5df1c, 0xcc2b41ef, 0x84fbb4df, 0xbff10a14}},  // TriangleUncompressedMips
    {{0x585a66e6, 0xcb334423, 0xbe821357, 0xc471f552}},  // UncompressedMips
    {{0x57094946, 0xc47b4603, 0x8cb8b6e8, 0x6221cd27}},  // GroupUncompressedMips
    {{0x6e756bc1, 0x839a438a, 0xad4a745e, 0x556c3851}},  // HistogramEntries
    {{0x400d972f, 0x76dd4337, 0x9900c6e9, 0xc9c46ffe}},  // GroupHistograms
    {{0x94beebda, 0x7ec347f0, 0xa5f1de0e, 0xcfbb851b}},  // MeshGroups
    {{0x68ce84e0, 0x7f4448f3, 0xbf58ba6e, 0x08d8cfd0}},  // MeshHistogramEntries
    {{0x02a37898, 0x74564056, 0x93b1bed7, 0x7f05386e}},  // MeshGroupHistograms
    {{0xf262d687, 0xb9284aeb, 0xa706803c, 0xcbedae52}},  // MeshDisplacementDirections
    {{0x25bf3c65, 0x29234ae1, 0x95efe43c, 0xeb87066c}},  // MeshDisplacementDirectionBounds
    {{0x9cdc3ad0, 0x92bb4a8a, 0xb4658759, 0x42d41d54}},  // MeshTriangleMappings
    {{0x90f9eed3, 0x4ec34974, 0x970c755c, 0xaf5b53a3}},  // MeshTriangleFlags
    {{0xac071cfe, 0xc01d430d, 0x936ff822, 0xa2d6b48e}},  // MeshPositions
    {{0x48f106db, 0x1daf410f, 0x8cf1c35c, 0x69559309}},  // MeshTriangleIndices
};

// The order serialize() writes standard properties in: the order of NVIDIA's writer as seen
// in ../shared/vectors/bary/valid (Groups, Triangles, Values, min/max, histograms, mesh
// properties), extended to the properties those files do not show.
inline constexpr StdProperty kCanonicalOrder[kStdPropertyCount] = {
    StdProperty::Groups,
    StdProperty::Triangles,
    StdProperty::Values,
    StdProperty::TriangleMinMaxs,
    StdProperty::TriangleUncompressedMips,
    StdProperty::UncompressedMips,
    StdProperty::GroupUncompressedMips,
    StdProperty::HistogramEntries,
    StdProperty::GroupHistograms,
    StdProperty::MeshGroups,
    StdProperty::MeshHistogramEntries,
    StdProperty::MeshGroupHistograms,
    StdProperty::MeshDisplacementDirectionBounds,
    StdProperty::MeshDisplacementDirections,
    StdProperty::MeshTriangleMappings,
    StdProperty::MeshTriangleFlags,
    StdProperty::MeshPositions,
    StdProperty::MeshTriangleIndices,
};

// "Values", "Groups", ... (the names above); nullptr out of range.
const char* std_property_name(StdProperty p);
// The standard property with this id, or -1.
int32_t find_std_property(const Uuid& id);
// Size of the info struct at the start of the property: 24 for Values, 16 for the Info16
// properties (TriangleMinMaxs, UncompressedMips and the mesh properties with a format), 0 for
// plain arrays (Groups, Triangles, histograms, MeshGroups, mip tables).
uint32_t std_property_info_size(StdProperty p);
// Element size of a plain-array property (56 for Groups, ...), 0 for the others.
uint32_t std_property_element_size(StdProperty p);

// ---- validation ---------------------------------------------------------------------------
// Stable reason codes: their numbers and names (problem_code_name) never change meaning.
enum class ProblemCode : uint16_t {
  // container (NVIDIA's rules)
  FileTooSmall = 1,        // fewer than 40 bytes
  Magic = 2,               // not AB 'BARY ' ddddd BB 0D 0A 1A 0A ("version format")
  Version = 3,             // version digits other than 00100
  FileSize = 4,            // file smaller than totalByteSize
  PropertyTable = 5,       // property table not at 40, not a multiple of 64, or outside the file
  PropertyOffset = 6,      // a property not at the running offset rounded up to 4
  PropertyBounds = 7,      // a property outside the file
  TotalSize = 8,           // end of the last property != totalByteSize
  Supercompression = 9,    // supercompressionScheme != 0
  MissingProperty = 10,    // Values, Groups or Triangles absent
  DuplicateProperty = 11,  // a standard id twice
  // content (NVIDIA's rules)
  InfoSize = 20,                 // property too short for its info struct and padding
  ValuesEmpty = 21,              // valueCount or valueByteSize is 0
  ValueAlignment = 22,           // DispC1 not 128, others below 4
  ValuesSize = 23,               // valueCount * valueByteSize != payload bytes
  ArraySize = 24,                // array length not a multiple of its element size
  GroupRange = 25,               // groups not ascending, overlapping, or outside the arrays
  BlockFormat = 26,              // block format outside the value format's range
  TriangleOffsetAlignment = 27,  // compressed offset not a multiple of the block size
  TriangleRange = 28,            // a triangle's values outside its group
  TriangleOverlap = 29,          // triangle offsets descending or overlapping
  SubdivLevel = 30,              // level above 15
  MissingHistograms = 31,        // DispC1 / OpaC1 without HistogramEntries + GroupHistograms
  HistogramGroups = 32,          // GroupHistograms count != group count
  HistogramRange = 33,           // a group's histogram range outside the entries
  MipsIncomplete = 34,           // some but not all of the three mip properties
  MipsFormat = 35,               // mips with a value format other than DispC1
  MeshPropertyFormat = 36,       // mesh property format / size / alignment not allowed
  PropertySize = 37,             // Info16 elementCount * elementByteSize != payload bytes
  MinMaxFormat = 38,             // TriangleMinMaxs in the wrong format
  MinMaxCount = 39,              // TriangleMinMaxs elementCount != 2 * triangles
  DisplacementFormat = 40,       // per-vertex values in a non-displacement format
  GroupBiasScale = 41,           // direction bounds present, group bias.r != 0 or scale.r != 1
  ValueByteSize = 42,            // valueByteSize does not match the value format
  MipsCount = 43,                // mip tables whose counts do not match triangles / groups
  NoTriangles = 44,              // Triangles holds no triangle (NVIDIA rejects an empty file)
  // stricter checks (Severity::Strict; NVIDIA accepts these files)
  TrailingBytes = 60,            // bytes after totalByteSize
  HistogramCount = 61,           // histogram counts != the group's (level, format) counts
  TriangleLevel = 62,            // triangle level outside its group's min/max
  ValueLayoutEnum = 63,          // valueLayout not u-major or bird curve
  ValueFrequencyEnum = 64,       // valueFrequency not per-vertex or per-triangle
  BlockLayout = 65,              // DispC1 / OpaC1 not bird curve, or the wrong frequency
  R11Range = 66,                 // an R11_unorm_pack16 value above 2047
  MinMaxOrder = 67,              // min > max
  PackedRange = 68,              // packed_align32 offset not 4-byte aligned
  UncompressedBlockFormat = 69,  // uncompressed triangle with blockFormat != 0
  MappingRange = 70,             // MeshTriangleMappings index out of range
  DuplicateId = 71,              // an unknown id twice
  NonzeroPadding = 72,           // a padding byte between properties or info and payload != 0
  PropertyReserved = 73,         // PropertyInfo padding / uncompressed length / global data != 0
  GroupLevels = 74,              // group minSubdivLevel > maxSubdivLevel
  FormatLevel = 75,              // DispC1 level above 5 or OpaC1 level above 12
  ValueFormatUnknown = 76,       // a value format outside the list in bary.md
  MipsElementFormat = 77,        // UncompressedMips not R11_unorm_packed_align32 with element size 1
  MipsRange = 78,      // a mip outside its group's mip bytes, unaligned, or overlapping; a group's outside the data
  MipsLevel = 79,      // a triangle's mip level not below the triangle's level
  SubLevelBits = 80,   // a DispC1 block below its format's level with set bits its decoder does not read
  MinMaxDecoded = 81,  // TriangleMinMaxs not the min and max of the triangle's (decoded) values
};

enum class Severity : uint8_t {
  Error = 0,   // NVIDIA's loader or validator rejects the file
  Strict = 1,  // NVIDIA accepts it; Microbake's stricter checks do not
};

struct Problem {
  ProblemCode code;
  Severity severity;
  int32_t property;     // StdProperty, or -1; for unknown properties see table_index
  int32_t table_index;  // index in the property table, or -1
  int64_t group;        // -1 when not about one group
  int64_t triangle;     // -1 when not about one triangle (file-global triangle index)
  uint64_t value;       // the offending value (meaning per code), else 0
  uint64_t expected;    // what was expected (meaning per code), else 0
};

// Where a standard property's parts sit in the file image (all offsets from data).
struct PropertySpan {
  int32_t table_index;      // -1: absent (or unusable: outside the file)
  uint64_t offset;          // property start
  uint64_t length;          // property length
  uint64_t payload_offset;  // after the info struct and its alignment padding
  uint64_t payload_length;
  uint32_t payload_alignment;  // from the info struct, else the element alignment 4
};

struct FileLayout {
  Header header;
  uint64_t property_count;  // entries in the table that lie inside the file
  PropertySpan std[kStdPropertyCount];
  ValuesInfo values_info;                       // valid when std[Values].table_index >= 0
  ElementInfo element_info[kStdPropertyCount];  // for Info16 properties
  uint64_t group_count;
  uint64_t triangle_count;
  uint32_t readable;  // 1 when header and property table could be read
};

struct ValidateOptions {
  uint32_t reserved;  // zero; all checks always run, strict ones carry Severity::Strict
};

// Validates the file image data[0, size). Writes at most `capacity` problems to `problems`
// (which may be nullptr when capacity is 0), in the order found, and returns the total
// number found (which may exceed capacity). `layout` may be nullptr; when given it is fully
// written. Never reads outside the buffer, whatever it holds.
size_t validate(const uint8_t* data, size_t size, const ValidateOptions* options, FileLayout* layout, Problem* problems,
                size_t capacity);

// "file_too_small", "magic", ...: the stable name of a code; "unknown" when not a code.
const char* problem_code_name(ProblemCode code);
// A sentence a person can act on. Writes at most `capacity` bytes including the NUL and
// returns the length it needed (like snprintf).
size_t format_problem(const Problem& problem, char* out, size_t capacity);

// Reads property table entry i (0-based) if it lies inside the buffer; returns false if not.
bool read_property_info(const uint8_t* data, size_t size, uint64_t index, PropertyInfo* out);

// ---- serialization ------------------------------------------------------------------------
struct PropertyInput {
  Uuid id;
  const uint8_t* info;  // info struct (24 B for Values, 16 B for Info16 properties), or nullptr
  uint32_t info_size;
  uint32_t payload_alignment;  // payload offset from the property start is a multiple of this (power of two, >= 1)
  const uint8_t* payload;
  uint64_t payload_size;
};

enum class WriteStatus : uint32_t {
  Ok = 0,
  BufferTooSmall = 1,     // out_capacity < the size; *written holds the size needed
  DuplicateStandard = 2,  // a standard property id given twice
  BadAlignment = 3,       // payload_alignment 0 or not a power of two
  TooLarge = 4,           // the file would exceed 2^63 bytes
};

// Size of the file image serialize() writes for these properties (0 on a status other than Ok).
uint64_t serialized_size(const PropertyInput* properties, size_t count, WriteStatus* status);
// Writes the file image to out (out_capacity bytes available); *written = bytes written, or
// the bytes needed on BufferTooSmall. The result depends only on the inputs' content.
WriteStatus serialize(const PropertyInput* properties, size_t count, uint8_t* out, uint64_t out_capacity,
                      uint64_t* written);

}  // namespace microbake::bary
