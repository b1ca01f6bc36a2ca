"""WOB from the hook load.

hook_dn   = (counts - offset_counts) * gain            (0.1 N; gain = [m, s] 0.1 N/count)
hook_lp   = first-order low-pass of hook_dn             (alpha Q14 = dt/(tau+dt))
wob_dn    = (tare_dn - hook_dn) + (corr(travel) - corr(travel_at_tare))

``corr`` is the depth-based correction table (piecewise linear in block travel; the
thesis corrects up to ~16 lbf with depth).  It is taken relative to the travel at the
tare so that a tare anywhere gives WOB = 0 there.  ``tare()`` captures the low-passed
hook load (call it off bottom, string hanging still).
"""
import array

from fx import mulsh, sat, interp_frac_q14, seg_inverse


class WobEstimator:
    def __init__(self, cfg):
        hl = cfg["hookload"]
        self.offset = hl["offset_counts"]
        self.g_m = hl["gain"][0]
        self.g_s = hl["gain"][1]
        wc = cfg["wob_correction"]
        t = wc["travel_dmm"]
        n = len(t)
        self.n = n
        self.ct = array.array("i", t)
        self.cc = array.array("i", wc["corr_dn"])
        self.inv_m = array.array("i", [0] * n)
        self.inv_s = array.array("i", [0] * n)
        for i in range(n - 1):
            m, s = seg_inverse(t[i + 1] - t[i])
            self.inv_m[i] = m
            self.inv_s[i] = s
        self.alpha = cfg["filters"]["hook_alpha_q14"]
        self.hook_dn = 0     # 0.1 N, latest sample
        self.hook_lp = 0     # 0.1 N, filtered
        self.primed = False
        self.tare_dn = 0     # 0.1 N off-bottom hook load
        self.tare_corr = 0   # corr(travel) at tare
        self.tared = False
        self.corr = 0
        self.wob_dn = 0

    def hook_from_counts(self, counts):
        return mulsh(sat(counts - self.offset, -(1 << 28), 1 << 28), self.g_m, self.g_s)

    def correction(self, travel):
        t = self.ct
        n = self.n
        if n == 1 or travel <= t[0]:
            return self.cc[0]
        if travel >= t[n - 1]:
            return self.cc[n - 1]
        i = 0
        while travel >= t[i + 1]:
            i += 1
        f = interp_frac_q14(travel, t[i], self.inv_m[i], self.inv_s[i])
        a = self.cc[i]
        return a + (((self.cc[i + 1] - a) * f) >> 14)

    def update(self, hook_dn, travel):
        """New (plausibility-checked) hook load sample; returns WOB in 0.1 N."""
        self.hook_dn = hook_dn
        if not self.primed:
            self.hook_lp = hook_dn
            self.primed = True
        else:
            self.hook_lp += mulsh(hook_dn - self.hook_lp, self.alpha, 14)
        self.corr = self.correction(travel)
        self.wob_dn = (self.tare_dn - hook_dn) + (self.corr - self.tare_corr)
        return self.wob_dn

    def tare(self):
        self.tare_dn = self.hook_lp
        self.tare_corr = self.corr
        self.tared = True
        self.wob_dn = (self.tare_dn - self.hook_dn)
