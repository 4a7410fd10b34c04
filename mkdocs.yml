site_name: pendulab
site_description: From equations to verified controllers for underactuated pendulums
docs_dir: docs
nav:
  - Home: index.md
  - Tutorials:
      - Furuta pendulum: tutorials/furuta.md
      - Five-bar linkage: tutorials/fivebar.md
      - Your own controller, observer and blocks: tutorials/blocks.md
      - From design to firmware: tutorials/firmware.md
      - Your rig, step by step: tutorials/board.md
      - Cart-pole and a mechanism of your own: tutorials/cartpole.md
      - Acrobot: tutorials/acrobot.md
      - Pendubot: tutorials/pendubot.md
      - Reaction-wheel pendulum: tutorials/reaction-wheel.md
      - QUBE-Servo 2: tutorials/qube-servo2.md
  - Your own mechanism: mechanisms.md
  - File formats: schema.md
  - From model to rig: rig.md
  - Board ↔ host protocol: protocol.md
  - Reproduction notes:
      - Furuta (thesis F): furuta.md
      - Five-bar (thesis B): fivebar.md
      - Observers and identification: observers.md
      - Swing-up: swingup.md
      - Robustness: robustness.md
  - Output folders, errors, the cache: outputs.md
  - Architecture: architecture.md
  - Performance: performance.md
  - API reference: api.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            show_source: false
            docstring_style: numpy
