// The inverse parameterization as the baker uses it (core/bake.h, BaseToOriginal): a point of a
// base face, given by barycentric weights, -> the point of the cleaned original surface that the
// levels sample there. The path: parameter point (parameter_triangle::from_barycentric) -> the
// patch's inverse map (PatchParameterization::locate: a face of the PatchDisk) -> the cut-mesh face
// that disk face is (PatchDisk::source_face) -> the original face it is part of
// (PatchLayout::cut_face_original), the barycentrics carried through the cut face's corners'
// places on that original face (PatchLayout::cut_vertex_original).
#pragma once

#include <vector>

#include "core/bake.h"
#include "core/mesh.h"
#include "core/status.h"

namespace pdemesh {

struct PatchLayout;
struct PatchParameterization;

// `params[f]` is base face f's patch parameterization (parameterize_patch(layout.patches[f])).
// The returned function refers to `params` (not copied): it must outlive the function; the
// layout's tables are copied in. Thread-safe. A point the inverse map does not find maps to
// OriginalPoint{kInvalidId} (the baker leaves that texel empty).
// Errors: invalid_input "bake_bad_input" (the layout has no provenance tables, or the sizes of
// layout, parameterizations and original do not match).
Result<BaseToOriginal> make_base_to_original(const TriangleMesh& original, const PatchLayout& layout,
                                             const std::vector<PatchParameterization>& params);

}  // namespace pdemesh
