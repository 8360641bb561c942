#!/usr/bin/env python3
"""The peer's side of BENCHMARKS.md's Cornell-box comparison: renders
../shared/scenes/reference/cbox/cbox.gltf in Mitsuba 3 at 320×240 with the path
integrator (max depth 18, box filter), as the reference's README describes it, and prints
the seconds, paths per second and channel means.

    pip install mitsuba            # 3.9.1; the llvm variant needs Debian's libllvm19
    DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM-19.so MI_VARIANT=llvm_ad_rgb \
        python3 tools/mitsuba_cbox.py SPP independent|multijitter|ldsampler OUT.exr

MI_RR_DEPTH sets where Russian roulette starts (default 5, Mitsuba's; 4 matches attend).

The glTF's meshes (no node transforms in this file) go to PLY files in /tmp/mts, its
materials become diffuse BSDFs, and the emissive quad a one-sided area emitter facing
into the room (its other side lights only the void above). Then `attend eval compare
../shared/scenes/reference/cbox/cycles_2048spp.exr OUT.exr` scores it.
"""
import json, struct, sys, time, os
import numpy as np
import mitsuba as mi
mi.set_variant(os.environ.get('MI_VARIANT', 'scalar_rgb'))
d = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..', 'shared', 'scenes', 'reference', 'cbox')
os.makedirs('/tmp/mts', exist_ok=True)
g = json.load(open(f'{d}/cbox.gltf'))
buf = open(f'{d}/cbox.bin', 'rb').read()
def acc(i):
    a = g['accessors'][i]; v = g['bufferViews'][a['bufferView']]
    n = {'SCALAR': 1, 'VEC3': 3, 'VEC2': 2}[a['type']]
    dt = {5126: np.float32, 5125: np.uint32, 5123: np.uint16}[a['componentType']]
    off = v.get('byteOffset', 0) + a.get('byteOffset', 0)
    return np.frombuffer(buf, dt, a['count'] * n, off).reshape(-1, n) if n > 1 else np.frombuffer(buf, dt, a['count'], off)
# Mitsuba starts Russian roulette at depth 5 by default, attend after 4 segments
# (DEFAULT_RR_DEPTH): MI_RR_DEPTH=4 gives both paths of the same expected length.
rr_depth = int(os.environ.get('MI_RR_DEPTH', '5'))
scene = {'type': 'scene', 'integrator': {'type': 'path', 'max_depth': 18, 'rr_depth': rr_depth}}
for node in g['nodes']:
    if 'mesh' not in node: continue
    m = g['meshes'][node['mesh']]
    for k, p in enumerate(m['primitives']):
        pos = acc(p['attributes']['POSITION']); idx = acc(p['indices']).reshape(-1, 3)
        path = f'/tmp/mts/{m["name"]}_{k}.ply'
        with open(path, 'wb') as f:
            f.write(f'ply\nformat binary_little_endian 1.0\nelement vertex {len(pos)}\nproperty float x\nproperty float y\nproperty float z\nelement face {len(idx)}\nproperty list uchar int vertex_indices\nend_header\n'.encode())
            f.write(pos.astype('<f4').tobytes())
            for t in idx: f.write(struct.pack('<Biii', 3, *map(int, t)))
        mat = g['materials'][p['material']]
        base = mat['pbrMetallicRoughness'].get('baseColorFactor', [1, 1, 1, 1])[:3]
        shape = {'type': 'ply', 'filename': path, 'bsdf': {'type': 'diffuse', 'reflectance': {'type': 'rgb', 'value': base}}}
        em = mat.get('emissiveFactor')
        if em:
            s = mat.get('extensions', {}).get('KHR_materials_emissive_strength', {}).get('emissiveStrength', 1)
            rad = [e * s for e in em]
            # One-sided in Mitsuba: keep the side facing down into the room.
            a, b, c = pos[idx[0]]
            up = np.cross(b - a, c - a)[1] > 0
            scene[f'{m["name"]}_{k}'] = dict(shape, flip_normals=bool(up), emitter={'type': 'area', 'radiance': {'type': 'rgb', 'value': rad}})
        else:
            scene[f'{m["name"]}_{k}'] = shape
cam = g['cameras'][0]['perspective']; t = [n for n in g['nodes'] if 'camera' in n][0]['translation']
spp = int(sys.argv[1]); sampler = sys.argv[2]; out = sys.argv[3]
scene['sensor'] = {'type': 'perspective', 'fov': float(np.degrees(cam['yfov'])), 'fov_axis': 'y',
    'to_world': mi.ScalarTransform4f().translate(t) @ mi.ScalarTransform4f().scale([-1, 1, -1]),
    'film': {'type': 'hdrfilm', 'width': 320, 'height': 240, 'rfilter': {'type': 'box'}, 'pixel_format': 'rgb'},
    'sampler': {'type': sampler, 'sample_count': spp, 'seed': 1}}
sc = mi.load_dict(scene)
import drjit as dr
mi.render(sc, spp=4); dr.sync_thread()  # JIT warm-up
t0 = time.time(); img = mi.render(sc, spp=spp); dr.eval(img); dr.sync_thread(); dt = time.time() - t0
mi.Bitmap(img).write(out)
a = np.array(img)
print(f'{sampler} {spp} spp, rr_depth {rr_depth}: {dt:.2f} s, {320*240*spp/dt/1e6:.3f} M paths/s, mean {a.reshape(-1,3).mean(0)}')
