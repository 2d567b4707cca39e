"""The bus pcap's Wireshark dissector, mrowa.lua (installed by `mrowa trace install`)."""
