"""The downhole link and near-bit data on the host: the short-hop and uplink decoders,
the link's BER measurement, the offline window analysis and the MARG orientation filter
(with its C kernel)."""
