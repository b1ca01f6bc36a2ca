import { loadMicroPython } from "@micropython/micropython-webassembly-pyscript";
const mp = await loadMicroPython({stdout: (s)=>process.stdout.write(s+"\n"), heapsize: 256*1024});
mp.runPython(`
import gc, micropython
print('start')
micropython.heap_lock()
print('locked')
micropython.heap_unlock()
print('unlocked')
def g():
    micropython.heap_lock()
    try:
        y = [1,2]
        r = 'no error'
    except MemoryError:
        r = 'memerr'
    micropython.heap_unlock()
    return r
print(g())
`);
