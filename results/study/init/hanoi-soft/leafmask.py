"""Copy a program checkpoint with the leaves' weights on every feature but top_A, top_B, top_C
zeroed (the features the Hanoi reference's leaves read): is the drift of imitation in the leaves?"""
import json, struct, sys, shutil, os, array
src, dst = sys.argv[1], sys.argv[2]
shutil.copytree(src, dst)
b = bytearray(open(os.path.join(src, 'policy.safetensors'), 'rb').read())
n = struct.unpack('<Q', b[:8])[0]; h = json.loads(b[8:8 + n])
keep = {1, 4, 7}  # top_A, top_B, top_C among count, top, bottom per peg
for name in ('actor.then.weight', 'actor.else.weight'):
    t = h[name]; s, e = t['data_offsets']; rows, cols = t['shape']
    a = array.array('f'); a.frombytes(bytes(b[8 + n + s:8 + n + e]))
    for r in range(rows):
        for c in range(cols):
            if c not in keep: a[r * cols + c] = 0.0
    b[8 + n + s:8 + n + e] = a.tobytes()
open(os.path.join(dst, 'policy.safetensors'), 'wb').write(b)
