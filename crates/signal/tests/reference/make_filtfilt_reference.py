"""Reference outputs of scipy's Butterworth design and zero-lag filtering, for
crates/signal/tests/filtfilt_reference.rs. Run once; the test reads the committed output
`filtfilt_reference.txt` and never calls Python.

    python3 make_filtfilt_reference.py > filtfilt_reference.txt

Input: a fixed 300-sample signal at 250 Hz (two sines, a ramp and seeded uniform noise).
For each case: scipy.signal.butter(order, cutoff/(fs/2), btype) as (b, a) and as sos, then
filtfilt(b, a, x, padlen=p) and sosfiltfilt(sos, x, padlen=p) with MATLAB's padding length
p = 3*(max(len(a), len(b)) - 1) unless the case says otherwise.
"""
import numpy as np
import scipy
from scipy import signal

fs = 250.0
n = 300
t = np.arange(n) / fs
rng = np.random.RandomState(0)
x = (np.sin(2 * np.pi * 3.0 * t) + 0.4 * np.sin(2 * np.pi * 35.0 * t + 0.3)
     + 0.8 * t + 0.1 * (rng.rand(n) - 0.5))

# name, btype, order, cutoff_hz, padlen (None: MATLAB's 3*(nfilt-1)), compare (b, a) output
cases = [
    ("papers_2nd_20hz", "lowpass", 2, 20.0, None, True),
    ("lowpass_4th_20hz", "lowpass", 4, 20.0, None, True),
    ("lowpass_5th_40hz", "lowpass", 5, 40.0, None, True),
    ("lowpass_8th_10hz", "lowpass", 8, 10.0, None, False),
    ("highpass_3rd_5hz", "highpass", 3, 5.0, None, True),
    ("lowpass_4th_6hz_pad60", "lowpass", 4, 6.0, 60, True),
]

def row(name, v):
    return name + " " + " ".join(repr(float(e)) for e in np.ravel(v))

print(f"# scipy {scipy.__version__}, numpy {np.__version__}; see make_filtfilt_reference.py")
print(row("x", x))
for name, btype, order, fc, padlen, compare_ba in cases:
    b, a = signal.butter(order, fc / (fs / 2), btype=btype)
    sos = signal.butter(order, fc / (fs / 2), btype=btype, output="sos")
    p = 3 * (max(len(a), len(b)) - 1) if padlen is None else padlen
    y_sos = signal.sosfiltfilt(sos, x, padlen=p)
    print(f"case {name} {btype} {order} {fc} {fs} {p} {int(compare_ba)}")
    print(row("b", b))
    print(row("a", a))
    print(row("sos", sos))
    if compare_ba:
        print(row("y_ba", signal.filtfilt(b, a, x, padlen=p)))
    print(row("y_sos", y_sos))
