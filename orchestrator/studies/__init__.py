"""The studies run on the engine: the paper's experiments as inputs (``scenarios``), the
figures of a run (``figures``, ``analysis``), frequency responses, the Table 3 reproduction
(``reproduce``, ``report*``), the LQG study and the coupling figures.
"""
