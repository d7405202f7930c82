// Facts about the standard .bary properties: names, ids, info and element sizes.
#include <cstring>

#include "microbake/bary.h"

namespace microbake::bary {

const char* std_property_name(StdProperty p) {
  static constexpr const char* kNames[kStdPropertyCount] = {
      "Values",
      "Groups",
      "Triangles",
      "TriangleMinMaxs",
      "TriangleUncompressedMips",
      "UncompressedMips",
      "GroupUncompressedMips",
      "HistogramEntries",
      "GroupHistograms",
      "MeshGroups",
      "MeshHistogramEntries",
      "MeshGroupHistograms",
      "MeshDisplacementDirections",
      "MeshDisplacementDirectionBounds",
      "MeshTriangleMappings",
      "MeshTriangleFlags",
      "MeshPositions",
      "MeshTriangleIndices",
  };
  const auto i = uint32_t(p);
  return i < kStdPropertyCount ? kNames[i] : nullptr;
}

int32_t find_std_property(const Uuid& id) {
  for (uint32_t i = 0; i < kStdPropertyCount; ++i)
    if (std::memcmp(&kStdPropertyIds[i], &id, sizeof(Uuid)) == 0) return int32_t(i);
  return -1;
}

uint32_t std_property_info_size(StdProperty p) {
  switch (p) {
    case StdProperty::Values: return sizeof(ValuesInfo);
    case StdProperty::TriangleMinMaxs:
    case StdProperty::UncompressedMips:
    case StdProperty::MeshDisplacementDirections:
    case StdProperty::MeshDisplacementDirectionBounds:
    case StdProperty::MeshTriangleMappings:
    case StdProperty::MeshTriangleFlags:
    case StdProperty::MeshPositions:
    case StdProperty::MeshTriangleIndices: return sizeof(ElementInfo);
    default: return 0;
  }
}

uint32_t std_property_element_size(StdProperty p) {
  switch (p) {
    case StdProperty::Groups: return sizeof(Group);
    case StdProperty::Triangles: return sizeof(Triangle);
    case StdProperty::TriangleUncompressedMips: return sizeof(TriangleUncompressedMip);
    case StdProperty::GroupUncompressedMips: return sizeof(GroupUncompressedMip);
    case StdProperty::HistogramEntries:
    case StdProperty::MeshHistogramEntries: return sizeof(HistogramEntry);
    case StdProperty::GroupHistograms:
    case StdProperty::MeshGroupHistograms: return sizeof(GroupHistogramRange);
    case StdProperty::MeshGroups: return sizeof(MeshGroup);
    default: return 0;
  }
}

}  // namespace microbake::bary
