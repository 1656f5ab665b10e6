"""The Appendix E benchmark: trials, their store, the protocol checks, the figures."""
