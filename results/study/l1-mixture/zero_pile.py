"""Copy a run directory with its actor's weights on features LO-HI zeroed (28-32: Stacking's pile
slots 3-7, never non-zero in a training state), to play it with `metaprl eval COPY`.
Usage (needs safetensors and numpy): python zero_pile.py SRC DST 28-32"""
import sys, shutil, os
from safetensors.numpy import load_file, save_file
src, dst, cols = sys.argv[1], sys.argv[2], sys.argv[3]
lo, hi = map(int, cols.split('-'))
shutil.rmtree(dst, ignore_errors=True); shutil.copytree(src, dst)
t = load_file(os.path.join(src, 'policy.safetensors'))
for k in ['actor.cond.gru.w_ih', 'actor.else.weight', 'actor.then.weight', 'actor.cond.theta']:
    if k in t:
        t[k][:, lo:hi+1] = 0.0
save_file(t, os.path.join(dst, 'policy.safetensors'))
