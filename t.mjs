import { loadMicroPython } from "@micropython/micropython-webassembly-pyscript";
const mp = await loadMicroPython({stdout: (s)=>process.stdout.write(s+"\n"), heapsize: 256*1024});
mp.FS.mkdir("/lib"); mp.FS.writeFile("/lib/foo.py", "def f(x):\n    return x*3\n");
mp.runPython(`
import sys, gc, micropython, time
sys.path.append('/lib')
import foo
print(sys.version, sys.implementation)
gc.collect(); a=gc.mem_alloc()
x=0
for i in range(1000): x = foo.f(i) + (x >> 1)
print('alloc', gc.mem_alloc()-a, x)
micropython.heap_lock()
try:
    y = [1,2]
    print('no error')
except MemoryError as e:
    r = 'memerr'
micropython.heap_unlock()
print(r)
print(time.ticks_us())
class C:
    def __init__(self): self.v=0
    def step(self, a): self.v = (self.v + a) >> 1; return self.v
c=C()
gc.collect(); a=gc.mem_alloc()
micropython.heap_lock()
for i in range(1000): c.step(i)
micropython.heap_unlock()
print('alloc2', gc.mem_alloc()-a)
`);
