"""The synthetic world that stands in for a recording studio: script, speech, head motion, face capture, truth.

It writes its recordings in the corpus format (`headpose_lib.corpus`), and nothing on the real-data path
imports it: a real corpus goes through exactly the same code from `corpus/` on.
"""
