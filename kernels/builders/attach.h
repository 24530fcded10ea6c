/* Linking a finished node below its parent, for the builders that make nodes top-down. */
#ifndef BVHKIT_ATTACH_H
#define BVHKIT_ATTACH_H

/* Node `child` becomes the left (side 0) or right child of `parent`, or the root when parent is
 * BVHKIT_INVALID. */
inline void attach(__global BvhNode* nodes, __global uint* parents, __global uint* root, uint parent, uint side,
                   uint child) {
  parents[child] = parent;
  if (parent == BVHKIT_INVALID)
    root[0] = child;
  else if (side == 0)
    nodes[parent].left = child;
  else
    nodes[parent].right = child;
}

#endif
