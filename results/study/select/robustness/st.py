import json, struct, sys, array
def load(p):
    b=open(p,'rb').read(); n=struct.unpack('<Q',b[:8])[0]; h=json.loads(b[8:8+n]); base=8+n; out={}
    for k,v in h.items():
        if k=='__metadata__': continue
        s,e=v['data_offsets']; a=array.array('f'); a.frombytes(b[base+s:base+e]); out[k]=(v['shape'],list(a))
    return out
if __name__ == '__main__':
    t=load(sys.argv[1])
    for k,(shape,a) in t.items():
        if len(shape)==2 and shape[1] in (35,9,100):
            d=shape[1]; rows=shape[0]
            m=lambda cols: max(abs(a[r*d+c]) for r in range(rows) for c in cols)
            print(k, shape, 'pile3-7 max', round(m(range(28,33)),5), 'pile0-2 max', round(m(range(25,28)),4), 'cell24', round(m([24]),4))
        else: print(k, shape)
