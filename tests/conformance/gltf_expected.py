#!/usr/bin/env python3
"""The expected geometry of every plain file of the glTF conformance set (../shared/conformance/gltf),
computed here independently of bvhkit's loader (plain Python, float64, straight from the glTF 2.0
specification), printed as the table tests/test_conformance.cpp holds:

    file, triangles, world bounds, the first and the last triangle's vertices

What it follows: the default scene (else scene 0); node matrix, else T * R * S with R normalised; parent *
child; triangles, strips (every other one with its first two vertices swapped) and fans; points and lines
skipped; accessors with byteStride, sparse substitution (with and without a bufferView) and normalised or
integer components (KHR_mesh_quantization); morph targets at their default weights (node weights over mesh
weights); skinned meshes posed by their joints' node transforms (the skinned node's own transform ignored);
EXT_mesh_gpu_instancing: the node's triangles once per instance, in instance order, each as node * T R S.

    python3 gltf_expected.py [CORPUS_DIR]
"""
import base64
import json
import math
import os
import struct
import sys

CORPUS = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), '../../../shared/conformance/gltf')
COMPONENT = {5120: ('b', 127.0), 5121: ('B', 255.0), 5122: ('h', 32767.0), 5123: ('H', 65535.0), 5125: ('I', None), 5126: ('f', None)}
SIZE = {'b': 1, 'B': 1, 'h': 2, 'H': 2, 'I': 4, 'f': 4}
COUNT = {'SCALAR': 1, 'VEC2': 2, 'VEC3': 3, 'VEC4': 4, 'MAT4': 16}


def matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(4)) for j in range(4)] for i in range(4)]


def identity():
    return [[1.0 if i == j else 0.0 for j in range(4)] for i in range(4)]


def trs(t, r, s):
    x, y, z, w = r
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    rot = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
           [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
           [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    m = identity()
    for i in range(3):
        for j in range(3):
            m[i][j] = rot[i][j] * s[j]
        m[i][3] = t[i]
    return m


def apply(m, p):
    return [m[i][0] * p[0] + m[i][1] * p[1] + m[i][2] * p[2] + m[i][3] for i in range(3)]


class File:
    def __init__(self, path):
        self.dir = os.path.dirname(path)
        raw = open(path, 'rb').read()
        self.bin = None
        if raw[:4] == b'glTF':
            length = struct.unpack('<I', raw[12:16])[0]
            self.j = json.loads(raw[20:20 + length])
            if len(raw) > 20 + length:
                self.bin = raw[28 + length:]
        else:
            self.j = json.loads(raw)
        self.buffers = [self.load_buffer(b) for b in self.j.get('buffers', [])]

    def load_buffer(self, b):
        uri = b.get('uri')
        if uri is None:
            return self.bin
        if uri.startswith('data:'):
            return base64.b64decode(uri.split(',', 1)[1])
        return open(os.path.join(self.dir, uri), 'rb').read()

    def view_elements(self, view_index, offset, fmt, n, count, stride_default):
        view = self.j['bufferViews'][view_index]
        data = self.buffers[view['buffer']]
        stride = view.get('byteStride', stride_default)
        begin = view.get('byteOffset', 0) + offset
        return [list(struct.unpack_from('<' + fmt * n, data, begin + i * stride)) for i in range(count)]

    def accessor(self, index):
        a = self.j['accessors'][index]
        fmt, norm = COMPONENT[a['componentType']]
        n = COUNT[a['type']]
        if 'bufferView' in a:
            values = self.view_elements(a['bufferView'], a.get('byteOffset', 0), fmt, n, a['count'], SIZE[fmt] * n)
        else:
            values = [[0] * n for _ in range(a['count'])]
        sparse = a.get('sparse')
        if sparse:
            ifmt, _ = COMPONENT[sparse['indices']['componentType']]
            idx = self.view_elements(sparse['indices']['bufferView'], sparse['indices'].get('byteOffset', 0), ifmt, 1,
                                     sparse['count'], SIZE[ifmt])
            val = self.view_elements(sparse['values']['bufferView'], sparse['values'].get('byteOffset', 0), fmt, n,
                                     sparse['count'], SIZE[fmt] * n)
            for (i,), v in zip(idx, val):
                values[i] = v
        if a.get('normalized') and norm:
            values = [[max(x / norm, -1.0) for x in v] for v in values]
        return [[float(x) for x in v] for v in values]


def flatten(path):
    f = File(path)
    j = f.j
    triangles = []
    nodes = j.get('nodes', [])
    world = {}

    def local(n):
        if 'matrix' in n:
            m = n['matrix']
            return [[m[c * 4 + r] for c in range(4)] for r in range(4)]
        return trs(n.get('translation', [0, 0, 0]), n.get('rotation', [0, 0, 0, 1]), n.get('scale', [1, 1, 1]))

    def walk(i, parent, order):
        world[i] = matmul(parent, local(nodes[i]))
        order.append(i)
        for c in nodes[i].get('children', []):
            walk(c, world[i], order)

    scene = j['scenes'][j.get('scene', 0)]
    order = []
    for root in scene['nodes']:
        walk(root, identity(), order)
    # joints may lie outside the scene's tree: every node's world transform from its own parents
    parents = {c: p for p, n in enumerate(nodes) for c in n.get('children', [])}

    def global_of(i):
        m = local(nodes[i])
        while i in parents:
            i = parents[i]
            m = matmul(local(nodes[i]), m)
        return m

    for i in order:
        node = nodes[i]
        if 'mesh' not in node:
            continue
        mesh = j['meshes'][node['mesh']]
        weights = node.get('weights', mesh.get('weights', []))
        instances = [world[i]]
        inst = node.get('extensions', {}).get('EXT_mesh_gpu_instancing')
        if inst:
            attrs = inst['attributes']
            count = j['accessors'][next(iter(attrs.values()))]['count']
            t = f.accessor(attrs['TRANSLATION']) if 'TRANSLATION' in attrs else [[0, 0, 0]] * count
            r = f.accessor(attrs['ROTATION']) if 'ROTATION' in attrs else [[0, 0, 0, 1]] * count
            s = f.accessor(attrs['SCALE']) if 'SCALE' in attrs else [[1, 1, 1]] * count
            instances = [matmul(world[i], trs(t[k], r[k], s[k])) for k in range(count)]
        for m in instances:
            for prim in mesh['primitives']:
                mode = prim.get('mode', 4)
                if mode < 4:
                    continue
                pos = f.accessor(prim['attributes']['POSITION'])
                for w, target in zip(weights, prim.get('targets', [])):
                    if 'POSITION' in target:
                        d = f.accessor(target['POSITION'])
                        pos = [[p[k] + w * d[v][k] for k in range(3)] for v, p in enumerate(pos)]
                if 'skin' in node:
                    skin = j['skins'][node['skin']]
                    ibm = f.accessor(skin['inverseBindMatrices']) if 'inverseBindMatrices' in skin else \
                        [sum(identity(), []) for _ in skin['joints']]
                    joint_m = [matmul(global_of(jn), [[b[c * 4 + r] for c in range(4)] for r in range(4)])
                               for jn, b in zip(skin['joints'], ibm)]
                    joints = f.accessor(prim['attributes']['JOINTS_0'])
                    wts = f.accessor(prim['attributes']['WEIGHTS_0'])
                    posed = []
                    for v, p in enumerate(pos):
                        q = [0.0, 0.0, 0.0]
                        for k in range(4):
                            if wts[v][k] != 0:
                                x = apply(joint_m[int(joints[v][k])], p)
                                q = [q[c] + wts[v][k] * x[c] for c in range(3)]
                        posed.append(q)
                    world_pos = posed
                else:
                    world_pos = [apply(m, p) for p in pos]
                idx = [int(x[0]) for x in f.accessor(prim['indices'])] if 'indices' in prim else list(range(len(pos)))
                if mode == 4:
                    tris = [idx[k:k + 3] for k in range(0, len(idx) - 2, 3)]
                elif mode == 5:
                    tris = [[idx[k], idx[k + 1], idx[k + 2]] if k % 2 == 0 else [idx[k], idx[k + 2], idx[k + 1]]
                            for k in range(len(idx) - 2)]
                else:
                    tris = [[idx[k + 1], idx[k + 2], idx[0]] for k in range(len(idx) - 2)]
                for t in tris:
                    triangles.append([world_pos[v] for v in t])
    return triangles


def main():
    files = []
    for root, _, names in os.walk(CORPUS):
        for n in names:
            if n.endswith('.gltf') or n.endswith('.glb'):
                files.append(os.path.relpath(os.path.join(root, n), CORPUS))
    for name in sorted(files):
        j = File(os.path.join(CORPUS, name)).j
        unsupported = [e for e in j.get('extensionsRequired', []) if e != 'KHR_mesh_quantization']
        if unsupported:
            print('    // %s: refused, it needs %s' % (name, ', '.join(unsupported)))
            continue
        tris = flatten(os.path.join(CORPUS, name))
        lo = [min(p[k] for t in tris for p in t) for k in range(3)]
        hi = [max(p[k] for t in tris for p in t) for k in range(3)]
        g = lambda v: '%.9g' % v
        vs = lambda t: ', '.join(g(p[k]) for p in t for k in range(3))
        print('    {"%s", %d, {%s}, {%s}, {%s}, {%s}},' % (name, len(tris), ', '.join(map(g, lo)), ', '.join(map(g, hi)),
                                                        vs(tris[0]), vs(tris[-1])))


if __name__ == '__main__':
    main()
