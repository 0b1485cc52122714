"""The pipeline stages: read a task, call the library, write the stage's files.

One module per stage. Each stage writes into a staging folder that is moved
into place only when the stage succeeds (:func:`robocert.io.output_dir`).
"""
