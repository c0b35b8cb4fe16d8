// The two functions of core/appearance.h that are more than data.
#include "core/appearance.h"

namespace pdemesh {

Material default_material() {
  Material m;
  m.name = "default";
  // 0.8 grey, non-metallic, mid roughness: what a plain clay render looks like in any PBR viewer.
  m.base_color_factor = {0.8, 0.8, 0.8, 1};
  m.metallic_factor = 0;
  m.roughness_factor = 0.5;
  m.double_sided = false;
  return m;
}

bool Appearance::worth_baking() const {
  if (!attributes.color0.empty()) return true;
  // Only the materials some face uses count: files often carry unused ones.
  std::vector<char> used(materials.size(), 0);
  if (face_material.empty()) {
    if (!materials.empty()) used[0] = 1;
  } else {
    for (std::uint32_t m : face_material) {
      if (m < used.size()) used[m] = 1;
    }
  }
  std::size_t count = 0;
  for (std::size_t m = 0; m < materials.size(); ++m) {
    if (!used[m]) continue;
    ++count;
    const Material& x = materials[m];
    for (const TextureRef* t : {&x.base_color_texture, &x.metallic_roughness_texture, &x.normal_texture,
                                &x.occlusion_texture, &x.emissive_texture}) {
      if (t->valid()) return true;
    }
  }
  return count > 1;
}

}  // namespace pdemesh
