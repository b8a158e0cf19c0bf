"""
amph_language.

Grammar and lexicon, CYK parser, Distributed Correspondence Graph grounding, NLU node,
pocketsphinx speech node and tools.
"""
