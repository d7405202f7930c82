// Names and sentences for the validator's problem codes.
#include <cinttypes>
#include <cstdio>

#include "microbake/bary.h"

namespace microbake::bary {

const char* problem_code_name(ProblemCode code) {
  switch (code) {
    case ProblemCode::FileTooSmall: return "file_too_small";
    case ProblemCode::Magic: return "magic";
    case ProblemCode::Version: return "version";
    case ProblemCode::FileSize: return "file_size";
    case ProblemCode::PropertyTable: return "property_table";
    case ProblemCode::PropertyOffset: return "property_offset";
    case ProblemCode::PropertyBounds: return "property_bounds";
    case ProblemCode::TotalSize: return "total_size";
    case ProblemCode::Supercompression: return "supercompression";
    case ProblemCode::MissingProperty: return "missing_property";
    case ProblemCode::DuplicateProperty: return "duplicate_property";
    case ProblemCode::InfoSize: return "info_size";
    case ProblemCode::ValuesEmpty: return "values_empty";
    case ProblemCode::ValueAlignment: return "value_alignment";
    case ProblemCode::ValuesSize: return "values_size";
    case ProblemCode::ArraySize: return "array_size";
    case ProblemCode::GroupRange: return "group_range";
    case ProblemCode::BlockFormat: return "block_format";
    case ProblemCode::TriangleOffsetAlignment: return "triangle_offset_alignment";
    case ProblemCode::TriangleRange: return "triangle_range";
    case ProblemCode::TriangleOverlap: return "triangle_overlap";
    case ProblemCode::SubdivLevel: return "subdiv_level";
    case ProblemCode::MissingHistograms: return "missing_histograms";
    case ProblemCode::HistogramGroups: return "histogram_groups";
    case ProblemCode::HistogramRange: return "histogram_range";
    case ProblemCode::MipsIncomplete: return "mips_incomplete";
    case ProblemCode::MipsFormat: return "mips_format";
    case ProblemCode::MeshPropertyFormat: return "mesh_property_format";
    case ProblemCode::PropertySize: return "property_size";
    case ProblemCode::MinMaxFormat: return "minmax_format";
    case ProblemCode::MinMaxCount: return "minmax_count";
    case ProblemCode::DisplacementFormat: return "displacement_format";
    case ProblemCode::GroupBiasScale: return "group_bias_scale";
    case ProblemCode::ValueByteSize: return "value_byte_size";
    case ProblemCode::MipsCount: return "mips_count";
    case ProblemCode::TrailingBytes: return "trailing_bytes";
    case ProblemCode::HistogramCount: return "histogram_count";
    case ProblemCode::TriangleLevel: return "triangle_level";
    case ProblemCode::ValueLayoutEnum: return "value_layout_enum";
    case ProblemCode::ValueFrequencyEnum: return "value_frequency_enum";
    case ProblemCode::BlockLayout: return "block_layout";
    case ProblemCode::R11Range: return "r11_range";
    case ProblemCode::MinMaxOrder: return "minmax_order";
    case ProblemCode::PackedRange: return "packed_range";
    case ProblemCode::UncompressedBlockFormat: return "uncompressed_block_format";
    case ProblemCode::MappingRange: return "mapping_range";
    case ProblemCode::DuplicateId: return "duplicate_id";
    case ProblemCode::NonzeroPadding: return "nonzero_padding";
    case ProblemCode::PropertyReserved: return "property_reserved";
    case ProblemCode::GroupLevels: return "group_levels";
    case ProblemCode::FormatLevel: return "format_level";
    case ProblemCode::ValueFormatUnknown: return "value_format_unknown";
    case ProblemCode::MipsElementFormat: return "mips_element_format";
    case ProblemCode::MipsRange: return "mips_range";
    case ProblemCode::MipsLevel: return "mips_level";
    case ProblemCode::NoTriangles: return "no_triangles";
    case ProblemCode::SubLevelBits: return "sublevel_bits";
    case ProblemCode::MinMaxDecoded: return "minmax_decoded";
  }
  return "unknown";
}

size_t format_problem(const Problem& p, char* out, size_t capacity) {
  const char* prop = p.property >= 0 ? std_property_name(StdProperty(p.property)) : nullptr;
  if (!prop) prop = "property";
  const uint64_t v = p.value, e = p.expected;
  const long long g = p.group, t = p.triangle;
  int n = 0;
  switch (p.code) {
    case ProblemCode::FileTooSmall:
      n = std::snprintf(out, capacity, "file has %" PRIu64 " bytes, a .bary header needs %" PRIu64, v, e);
      break;
    case ProblemCode::Magic:
      n = std::snprintf(out, capacity,
                        "not a .bary file: the first 16 bytes are not the magic AB 'BARY 00100' BB 0D 0A 1A 0A");
      break;
    case ProblemCode::Version:
      n = std::snprintf(out, capacity, ".bary version %05" PRIu64 " is not supported (only 00100)", v);
      break;
    case ProblemCode::FileSize:
      n = std::snprintf(out, capacity, "file is truncated: %" PRIu64 " bytes, header totalByteSize says %" PRIu64, v,
                        e);
      break;
    case ProblemCode::PropertyTable:
      n = std::snprintf(out, capacity,
                        "property table is malformed: found %" PRIu64 ", expected %" PRIu64
                        " (offset 40, length a multiple of 64, inside the file)",
                        v, e);
      break;
    case ProblemCode::PropertyOffset:
      n = std::snprintf(out, capacity,
                        "%s starts at byte %" PRIu64 ", expected %" PRIu64
                        " (properties are packed in table order, 4-byte aligned)",
                        prop, v, e);
      break;
    case ProblemCode::PropertyBounds:
      n = std::snprintf(out, capacity, "%s at byte %" PRIu64 " extends past the end of the file (%" PRIu64 " bytes)",
                        prop, v, e);
      break;
    case ProblemCode::TotalSize:
      n = std::snprintf(out, capacity, "properties end at byte %" PRIu64 " but totalByteSize is %" PRIu64, v, e);
      break;
    case ProblemCode::Supercompression:
      n = std::snprintf(out, capacity, "%s uses supercompression scheme %" PRIu64 "; only 0 (none) is allowed", prop,
                        v);
      break;
    case ProblemCode::MissingProperty: n = std::snprintf(out, capacity, "required property %s is missing", prop); break;
    case ProblemCode::DuplicateProperty:
      n = std::snprintf(out, capacity,
                        "%s appears again at table entry %" PRIu64 "; a standard property may appear once", prop, v);
      break;
    case ProblemCode::InfoSize:
      n = std::snprintf(out, capacity, "%s has %" PRIu64 " bytes, its info struct and padding need %" PRIu64, prop, v,
                        e);
      break;
    case ProblemCode::ValuesEmpty:
      n = std::snprintf(out, capacity,
                        "Values has valueCount %" PRIu64 " and valueByteSize %" PRIu64 "; both must be non-zero", v, e);
      break;
    case ProblemCode::ValueAlignment:
      n = std::snprintf(out, capacity, "valueByteAlignment is %" PRIu64 "; it must be %s%" PRIu64, v,
                        e == 128 ? "exactly " : "a power of two >= ", e);
      break;
    case ProblemCode::ValuesSize:
      n = std::snprintf(out, capacity, "Values payload has %" PRIu64 " bytes, valueCount x valueByteSize is %" PRIu64,
                        v, e);
      break;
    case ProblemCode::ArraySize:
      n = std::snprintf(out, capacity, "%s has %" PRIu64 " bytes, not a whole number of elements", prop, v);
      break;
    case ProblemCode::GroupRange:
      n = std::snprintf(out, capacity,
                        "group %lld: range ends or starts at %" PRIu64 ", limit %" PRIu64
                        " (groups must be ascending, non-overlapping and inside the arrays)",
                        g, v, e);
      break;
    case ProblemCode::BlockFormat:
      n = std::snprintf(out, capacity,
                        "triangle %lld: block format %" PRIu64 " is not valid for the value format (1..%" PRIu64 ")", t,
                        v, e);
      break;
    case ProblemCode::TriangleOffsetAlignment:
      n = std::snprintf(out, capacity,
                        "triangle %lld: valuesOffset %" PRIu64 " is not a multiple of the %" PRIu64 "-byte block", t, v,
                        e);
      break;
    case ProblemCode::TriangleRange:
      n = std::snprintf(out, capacity,
                        "triangle %lld: its values end at %" PRIu64 ", past the %" PRIu64 " values of group %lld", t, v,
                        e, g);
      break;
    case ProblemCode::TriangleOverlap:
      n = std::snprintf(out, capacity,
                        "triangle %lld: valuesOffset %" PRIu64 " overlaps the previous triangle (ends at %" PRIu64 ")",
                        t, v, e);
      break;
    case ProblemCode::SubdivLevel:
      n = std::snprintf(out, capacity, "%s: subdivision level %" PRIu64 " is above %" PRIu64 "%s",
                        t >= 0 ? "triangle" : "group", v, e, "");
      break;
    case ProblemCode::MissingHistograms:
      n = std::snprintf(out, capacity,
                        "block-compressed values (format %" PRIu64 ") need HistogramEntries and GroupHistograms", v);
      break;
    case ProblemCode::HistogramGroups:
      n = std::snprintf(out, capacity, "GroupHistograms has %" PRIu64 " ranges for %" PRIu64 " groups", v, e);
      break;
    case ProblemCode::HistogramRange:
      n = std::snprintf(out, capacity, "%s of group %lld ends at entry %" PRIu64 ", past the %" PRIu64 " entries", prop,
                        g, v, e);
      break;
    case ProblemCode::MipsIncomplete:
      n = std::snprintf(out, capacity, "%" PRIu64 " of the 3 uncompressed-mip properties present; give all or none", v);
      break;
    case ProblemCode::MipsFormat:
      n = std::snprintf(out, capacity, "uncompressed mips are only allowed with DispC1 values (format is %" PRIu64 ")",
                        v);
      break;
    case ProblemCode::MeshPropertyFormat:
      n = std::snprintf(out, capacity,
                        "%s: element format %" PRIu64 " with size %" PRIu64 " (or its alignment) is not allowed", prop,
                        v, e);
      break;
    case ProblemCode::PropertySize:
      n = std::snprintf(out, capacity, "%s payload has %" PRIu64 " bytes, elementCount x elementByteSize is %" PRIu64,
                        prop, v, e);
      break;
    case ProblemCode::MinMaxFormat:
      n = std::snprintf(out, capacity, "TriangleMinMaxs format is %" PRIu64 ", expected %" PRIu64, v, e);
      break;
    case ProblemCode::MinMaxCount:
      n = std::snprintf(out, capacity, "TriangleMinMaxs has %" PRIu64 " elements, expected 2 per triangle = %" PRIu64,
                        v, e);
      break;
    case ProblemCode::DisplacementFormat:
      n = std::snprintf(out, capacity, "per-vertex values use format %" PRIu64 ", which is not a displacement format",
                        v);
      break;
    case ProblemCode::GroupBiasScale:
      n = std::snprintf(out, capacity,
                        "group %lld: with direction bounds present, floatBias.r must be 0 and floatScale.r 1", g);
      break;
    case ProblemCode::ValueByteSize:
      n = std::snprintf(out, capacity, "valueByteSize is %" PRIu64 ", the value format needs %" PRIu64, v, e);
      break;
    case ProblemCode::MipsCount:
      n = std::snprintf(out, capacity, "%s has %" PRIu64 " entries, expected %" PRIu64, prop, v, e);
      break;
    case ProblemCode::TrailingBytes:
      n = std::snprintf(out, capacity, "%" PRIu64 " bytes after totalByteSize", v);
      break;
    case ProblemCode::HistogramCount:
      n = std::snprintf(out, capacity,
                        "group %lld: histogram lists %" PRIu64 " triangles for a (level, format) that has %" PRIu64, g,
                        v, e);
      break;
    case ProblemCode::TriangleLevel:
      n = std::snprintf(out, capacity, "triangle %lld: level %" PRIu64 " is outside group %lld's min/max levels", t, v,
                        g);
      break;
    case ProblemCode::ValueLayoutEnum:
      n = std::snprintf(out, capacity, "valueLayout %" PRIu64 " is not 1 (u-major) or 2 (bird curve)", v);
      break;
    case ProblemCode::ValueFrequencyEnum:
      n = std::snprintf(out, capacity, "valueFrequency %" PRIu64 " is not 1 (per-vertex) or 2 (per-triangle)", v);
      break;
    case ProblemCode::BlockLayout:
      n = std::snprintf(out, capacity,
                        "block-compressed values need bird-curve layout and their frequency (layout %" PRIu64
                        ", frequency %" PRIu64 ")",
                        v, e);
      break;
    case ProblemCode::R11Range:
      n = std::snprintf(out, capacity, "%s holds the R11 value %" PRIu64 ", above %" PRIu64, prop, v, e);
      break;
    case ProblemCode::MinMaxOrder:
      n = std::snprintf(out, capacity, "triangle %lld: min %" PRIu64 " is greater than max %" PRIu64, t, v, e);
      break;
    case ProblemCode::PackedRange:
      n = std::snprintf(out, capacity, "triangle %lld: packed valuesOffset %" PRIu64 " is not 4-byte aligned", t, v);
      break;
    case ProblemCode::UncompressedBlockFormat:
      n = std::snprintf(out, capacity, "triangle %lld: uncompressed values with blockFormat %" PRIu64 " (must be 0)", t,
                        v);
      break;
    case ProblemCode::MappingRange:
      n = std::snprintf(out, capacity, "MeshTriangleMappings[%lld] = %lld is outside the %" PRIu64 " bary triangles", t,
                        (long long)(int64_t)v, e);
      break;
    case ProblemCode::DuplicateId:
      n = std::snprintf(out, capacity, "property id %08" PRIx64 "... appears more than once", v);
      break;
    case ProblemCode::NonzeroPadding:
      n = std::snprintf(out, capacity, "padding byte at offset %" PRIu64 " is not zero", v);
      break;
    case ProblemCode::PropertyReserved:
      n = std::snprintf(out, capacity,
                        "%s: reserved PropertyInfo fields (padding, uncompressed length, global data) are not zero",
                        prop);
      break;
    case ProblemCode::GroupLevels:
      n = std::snprintf(out, capacity, "group %lld: minSubdivLevel %" PRIu64 " is above maxSubdivLevel %" PRIu64, g, v,
                        e);
      break;
    case ProblemCode::FormatLevel:
      n = std::snprintf(out, capacity, "triangle %lld: level %" PRIu64 " is above the format's maximum %" PRIu64, t, v,
                        e);
      break;
    case ProblemCode::ValueFormatUnknown:
      n = std::snprintf(out, capacity, "value format %" PRIu64 " is not a known .bary format", v);
      break;
    case ProblemCode::MipsElementFormat:
      n = std::snprintf(out, capacity,
                        "UncompressedMips element format %" PRIu64 " (byte size %" PRIu64
                        "): DispC1 mips are R11_unorm_packed_align32 (1000397002), element size 1",
                        v, e);
      break;
    case ProblemCode::MipsRange:
      if (t >= 0)
        n = std::snprintf(out, capacity,
                          "triangle %lld: its mip at byte %" PRIu64 " (%" PRIu64
                          " bytes of group %lld's mips) is unaligned, overlaps the previous one or lies outside them",
                          t, v, e, g);
      else
        n = std::snprintf(out, capacity,
                          "group %lld: its mips end at byte %" PRIu64 ", past the %" PRIu64
                          " bytes of UncompressedMips, or overlap the previous group's",
                          g, v, e);
      break;
    case ProblemCode::MipsLevel:
      n = std::snprintf(out, capacity,
                        "triangle %lld: mip level %" PRIu64 " is not below the triangle's level %" PRIu64, t, v, e);
      break;
    case ProblemCode::NoTriangles:
      n = std::snprintf(out, capacity,
                        "the file holds no triangle; NVIDIA's loader rejects an empty Triangles property (nothing to "
                        "store: e.g. every opacity triangle became a special index)");
      break;
    case ProblemCode::SubLevelBits:
      n = std::snprintf(out, capacity,
                        "triangle %lld: its lvl%" PRIu64 " block decoded at level %" PRIu64 " has bit %" PRIu64
                        " set, which the decoder does not read there (shifts below the block level come from the "
                        "fields of the triangle's level: the writer meant other shifts than a renderer uses)",
                        t, (e >> 8) + 2, e & 0xFF, v);
      break;
    case ProblemCode::MinMaxDecoded:
      n = std::snprintf(out, capacity,
                        "triangle %lld: TriangleMinMaxs gives [%" PRIu64 ", %" PRIu64
                        "] but its decoded values span [%" PRIu64 ", %" PRIu64 "]",
                        t, v >> 16, v & 0xFFFF, e >> 16, e & 0xFFFF);
      break;
    default: n = std::snprintf(out, capacity, "unknown problem %u", unsigned(p.code)); break;
  }
  return n < 0 ? 0 : size_t(n);
}

}  // namespace microbake::bary
