# Every dataset, checkpoint and generated artefact of wag. Schema: wag/data/manifest.py.
# Check with `wag data list` and `wag data verify [ID ...]`.
version: 1
entries:
  # ---- real imagery (optional: a user who holds it points wag at it; nothing here downloads) ----
  - id: vigor
    kind: real
    description: |
      VIGOR cross-view dataset (Zhu et al., CVPR 2021): aerial images and street panoramas of
      Chicago, NewYork, SanFrancisco and Seattle, with same-area and cross-area splits.
      Trains the network on real imagery (wag train --data vigor --root PATH); VIGOR's Chicago
      also opens as a world (vigor:PATH[:CITY]).
    source: "Request access from the authors: https://github.com/Jeff-Zilence/VIGOR (Google Drive / form)."
    license: "Research use only under the VIGOR authors' terms; imagery (c) Google: do not redistribute."
    layout: |
      $WAG_DATA/VIGOR/<City>/panorama/<id>,<lat>,<lng>,.jpg and <City>/satellite/satellite_<lat>_<lng>.png
      (640 x 640; m/px: NewYork 0.113248, Seattle 0.100817, SanFrancisco 0.118141, Chicago 0.111262);
      $WAG_DATA/VIGOR/splits/<City>/{satellite_list.txt, same_area_balanced_train.txt,
      same_area_balanced_test.txt, pano_label_balanced.txt}: 13 fields per line (panorama, then 4 x
      (satellite, row offset, column offset)); the panorama stands at row 320 + row offset and
      column 320 - column offset of each aerial image. Any other folder works with --root PATH.
    root: data
    required: false
    command: "unpack VIGOR to $WAG_DATA/VIGOR (or pass --root PATH); wag data verify vigor"
    used_by: [wag train --data vigor, wag.data.vigor.VigorDataset, wag.world.real_vigor.VigorWorld]
    files:
      - {path: VIGOR/splits/Chicago/satellite_list.txt, sha256: null, size: null}
      - {path: VIGOR/splits/Chicago/same_area_balanced_train.txt, sha256: null, size: null}
      - {path: VIGOR/splits/Chicago/same_area_balanced_test.txt, sha256: null, size: null}
      - {path: VIGOR/splits/Chicago/pano_label_balanced.txt, sha256: null, size: null}
      - {path: VIGOR/splits/NewYork/satellite_list.txt, sha256: null, size: null}
      - {path: VIGOR/splits/NewYork/pano_label_balanced.txt, sha256: null, size: null}
      - {path: VIGOR/splits/SanFrancisco/satellite_list.txt, sha256: null, size: null}
      - {path: VIGOR/splits/SanFrancisco/pano_label_balanced.txt, sha256: null, size: null}
      - {path: VIGOR/splits/Seattle/satellite_list.txt, sha256: null, size: null}
      - {path: VIGOR/splits/Seattle/pano_label_balanced.txt, sha256: null, size: null}
    extra: {protocols: {same: "train/test on all four cities", cross: "train NewYork+Seattle, test SanFrancisco+Chicago"}}
  - id: google-tiles-chicago
    kind: real
    description: |
      Google Static Maps satellite tiles of the paper's Chicago grid: 256 x 256 tiles of 60 m
      (15.36 km square), each a 640 x 640 image at zoom 20 (0.111 m/px) centred on its tile and
      cropped to the 60 m footprint when read. Opens as a world with real:chicago.
    source: "Google Maps Static API (maptype=satellite), fetched by wag with the user's own API key."
    license: |
      Google Maps Platform Terms of Service (https://cloud.google.com/maps-platform/terms): keep
      Google's attribution, do not redistribute the images, respect the terms' caching limits;
      the user's key and billing account are responsible for the requests (65,536 for the grid).
    layout: |
      $WAG_DATA/real/chicago/tiles/<i>_<j>.png (row i from the north, column j from the west, as served);
      $WAG_DATA/real/chicago/tiles.json (grid, frame, zoom, size, crop box per row, provenance, no key).
    root: data
    required: false
    command: "wag data fetch-tiles chicago --key-env GOOGLE_MAPS_KEY [--window I0:I1,J0:J1] [--rate 10]"
    used_by: [wag.world.real.RealWorld, wag embed real:chicago, experiments on real imagery]
    files:
      - {path: real/chicago/tiles.json, sha256: null, size: null}
  - id: google-tiles-singapore
    kind: real
    description: |
      Google Static Maps satellite tiles of Singapore One-North: 16 x 16 tiles of 90 m (1.44 km
      square), zoom 20 (0.149 m/px, 95.5 m per image), cropped to 90 m when read.
    source: "Google Maps Static API (maptype=satellite), fetched by wag with the user's own API key."
    license: "Google Maps Platform Terms of Service (https://cloud.google.com/maps-platform/terms); do not redistribute."
    layout: "$WAG_DATA/real/singapore/tiles/<i>_<j>.png and tiles.json (as google-tiles-chicago)."
    root: data
    required: false
    command: "wag data fetch-tiles singapore --key-env GOOGLE_MAPS_KEY"
    used_by: [wag.world.real.RealWorld]
    files:
      - {path: real/singapore/tiles.json, sha256: null, size: null}
  - id: streetview-route-singapore
    kind: real
    description: |
      360-degree north-aligned panoramas along a user-supplied route through One-North (the paper's
      path is about 5 km), each assembled from Street View Static API views of one panorama (headings
      0, 90, 180, 270, field of view 90, pitch 0: the band within about 35 degrees of the horizon;
      --pitches 0,60,-60 gives nearly the whole sphere from 12 views); opens with the area as
      real:singapore, route ROUTE.
    source: "Google Street View Static API (metadata endpoint + views), fetched by wag with the user's API key."
    license: "Google Maps Platform Terms of Service (https://cloud.google.com/maps-platform/terms); do not redistribute."
    layout: |
      $WAG_DATA/real/singapore/routes/<route>/route.json (points: requested and snapped lat/lon, xy,
      pano id, date), meta/<k>.json, views/<k>_<heading>[_p<pitch>].jpg, pano/<k>.png (320 x 640
      equirectangular, full sphere, north at column 0, black where no view sees).
    root: data
    required: false
    command: "wag data fetch-panoramas singapore --route one-north.csv --spacing-m 50 --key-env GOOGLE_MAPS_KEY"
    used_by: [wag.world.real.RealWorld.route, wag.world.real.RealWorld.render_panorama]
    files:
      - {path: real/singapore/routes/one-north/route.json, sha256: null, size: null}
  # ---- the synthetic worlds (embedded default: nothing to download) ----
  - id: world-chicago
    kind: synthetic
    description: |
      The synthetic Chicago of wag.world (generator wag-world-1.1, preset chicago, seed 0, default
      difficulty 1.0): 256 x 256 tiles of 60 m (15.36 km square, origin (0, 0) m, frame origin
      41.812 N, 87.724 W). The digest is the sha256 of the generator version followed by the raw
      pixels of six 64 px tiles and four 64 x 256 panoramas (wag.world.digest.SAMPLES), so an
      accidental change of the generator is caught.
    source: "Generated on the fly by wag.world (load_world('chicago', seed=0)); no data."
    license: "Same as wag."
    layout: "In memory, rendered lazily in chunks of 16 x 16 tiles; reference gallery docs/gallery_chicago.png."
    root: repo
    required: true
    command: "wag world info chicago; wag world gallery chicago -o docs/gallery_chicago.png"
    used_by: [wag.world.load_world, wag train, wag embed, experiments C-1 C-2 C-3, notebooks, tests]
    files:
      - {digest: "wag.world.digest:chicago_sample", sha256: 7d0adfd60c362fb262a898a8cd798fe33de215543948b12eba78c7b916682659, size: 270349}
    extra: {generator: wag-world-1.1, preset: chicago, seed: 0, difficulty: 1.0, extent_m: [0.0, 0.0, 15360.0, 15360.0], tiles: [256, 256], tile_m: 60.0}
  - id: world-singapore
    kind: synthetic
    description: |
      The synthetic Singapore (One-North) of wag.world (generator wag-world-1.1, preset singapore,
      seed 0, default difficulty 1.0): 16 x 16 tiles of 90 m (1.44 km square, origin (0, 0) m,
      frame origin 1.2935 N, 103.7805 E). Digest: generator version + three 64 px tiles and two
      64 x 256 panoramas (wag.world.digest.SAMPLES).
    source: "Generated on the fly by wag.world (load_world('singapore', seed=0)); no data."
    license: "Same as wag."
    layout: "In memory, rendered lazily in chunks of 8 x 8 tiles; reference gallery docs/gallery_singapore.png."
    root: repo
    required: true
    command: "wag world info singapore; wag world gallery singapore -o docs/gallery_singapore.png"
    used_by: [wag.world.load_world, experiments singapore, notebooks, tests]
    files:
      - {digest: "wag.world.digest:singapore_sample", sha256: 94aa45e53fdbf4e7f19a6cc7775c64e5e96d4d26aa9637d2accc37c6bf272eac, size: 135181}
    extra: {generator: wag-world-1.1, preset: singapore, seed: 0, difficulty: 1.0, extent_m: [0.0, 0.0, 1440.0, 1440.0], tiles: [16, 16], tile_m: 90.0}
  - id: world-manhattan
    kind: synthetic
    description: |
      A training style of wag.world (issue 13; generator wag-world-1.1, preset manhattan, seed 0,
      default difficulty 1.0): a dense high-rise grid: long 250 x 80 m blocks between wide avenues, towers wall to wall in the core, brick walk-ups, a 750 m x 3.2 km central park, a waterfront. 128 x 128 tiles of 60 m (7.68 km square, origin (0, 0) m,
      frame origin 40.700 N, 74.020 W). Training and validation use seeds 1000 and up only; seed 0 holds
      the style's test region for retrieval. Digest: generator version + three 64 px tiles and
      two 64 x 256 panoramas (wag.world.digest.SAMPLES).
    source: "Generated on the fly by wag.world (load_world('manhattan', seed=0)); no data."
    license: "Same as wag."
    layout: "In memory, rendered lazily in chunks of 16 x 16 tiles; reference gallery docs/gallery_manhattan.png."
    root: repo
    required: true
    command: "wag world info manhattan; wag world gallery manhattan -o docs/gallery_manhattan.png"
    used_by: [wag.world.load_world, wag train --styles, wag eval-retrieval, tests]
    files:
      - {digest: "wag.world.digest:manhattan_sample", sha256: b5df3fd09ac689af58ae1c312a2ef3a83c2837ee799fda57322f5204a242869b, size: 135181}
    extra: {generator: wag-world-1.1, preset: manhattan, seed: 0, difficulty: 1.0, extent_m: [0.0, 0.0, 7680.0, 7680.0], tiles: [128, 128], tile_m: 60.0}
  - id: world-seattle
    kind: synthetic
    description: |
      A training style of wag.world (issue 13; generator wag-world-1.1, preset seattle, seed 0,
      default difficulty 1.0): curving irregular streets, a small core, detached shingled houses in wooded yards, forested greenbelts, a lake shore (the ground is flat: hills are not modelled). 128 x 128 tiles of 60 m (7.68 km square, origin (0, 0) m,
      frame origin 47.560 N, 122.420 W). Training and validation use seeds 1000 and up only; seed 0 holds
      the style's test region for retrieval. Digest: generator version + three 64 px tiles and
      two 64 x 256 panoramas (wag.world.digest.SAMPLES).
    source: "Generated on the fly by wag.world (load_world('seattle', seed=0)); no data."
    license: "Same as wag."
    layout: "In memory, rendered lazily in chunks of 16 x 16 tiles; reference gallery docs/gallery_seattle.png."
    root: repo
    required: true
    command: "wag world info seattle; wag world gallery seattle -o docs/gallery_seattle.png"
    used_by: [wag.world.load_world, wag train --styles, wag eval-retrieval, tests]
    files:
      - {digest: "wag.world.digest:seattle_sample", sha256: 32fa293e7fdd6169aa9cd762db51a24247cac3906ef09abe75d4fa50eac4c159, size: 135181}
    extra: {generator: wag-world-1.1, preset: seattle, seed: 0, difficulty: 1.0, extent_m: [0.0, 0.0, 7680.0, 7680.0], tiles: [128, 128], tile_m: 60.0}
  - id: world-sanfrancisco
    kind: synthetic
    description: |
      A training style of wag.world (issue 13; generator wag-world-1.1, preset sanfrancisco, seed 0,
      default difficulty 1.0): a straight grid of 160 x 75 m blocks of contiguous pastel row houses, a downtown, a 4 km x 600 m park, hardly a street tree (flat ground). 128 x 128 tiles of 60 m (7.68 km square, origin (0, 0) m,
      frame origin 37.700 N, 122.510 W). Training and validation use seeds 1000 and up only; seed 0 holds
      the style's test region for retrieval. Digest: generator version + three 64 px tiles and
      two 64 x 256 panoramas (wag.world.digest.SAMPLES).
    source: "Generated on the fly by wag.world (load_world('sanfrancisco', seed=0)); no data."
    license: "Same as wag."
    layout: "In memory, rendered lazily in chunks of 16 x 16 tiles; reference gallery docs/gallery_sanfrancisco.png."
    root: repo
    required: true
    command: "wag world info sanfrancisco; wag world gallery sanfrancisco -o docs/gallery_sanfrancisco.png"
    used_by: [wag.world.load_world, wag train --styles, wag eval-retrieval, tests]
    files:
      - {digest: "wag.world.digest:sanfrancisco_sample", sha256: 5fa0507358ee28679d855b69e8be191e1b080b5b4ca1f0dd54fcb83fb3b6007b, size: 135181}
    extra: {generator: wag-world-1.1, preset: sanfrancisco, seed: 0, difficulty: 1.0, extent_m: [0.0, 0.0, 7680.0, 7680.0], tiles: [128, 128], tile_m: 60.0}
  - id: ckpt-seen-city-baseline
    kind: checkpoint
    description: 'The seen-city reference (retired from the experiments): the binomial network trained on the
      default Chicago world itself (seed 0, its train and val regions), as shipped before the unseen-worlds
      protocol. On seed 0 it recognises a city it has seen; on any other seed it fails (issue 18). Runs with it
      on seed 0 need --allow-train-world; wag diagnose compares it with the shipped networks.'
    source: Trained in this repository on the synthetic world (no external data or weights).
    license: Same as wag.
    layout: 'wag/checkpoints/seen-city-baseline.pt: torch.save dict (format wag-siamese v1: model_config, state_dict, payload_sha256,
      meta)'
    root: repo
    required: false
    command: 'git checkout 225f58f && make checkpoints  # the commit that trained it; then rename to
      seen-city-baseline.pt'
    used_by:
    - wag.nn.load_checkpoint
    - wag embed
    - wag eval-retrieval
    - experiments
    - notebooks
    files:
    - path: wag/checkpoints/seen-city-baseline.pt
      sha256: db793965b033880a5ec208bd6798b76def0c74d6ab5098a417659fef2ded94ab
      size: 1455989
    extra:
      preset: baseline
      epochs: 16
      epochs_total: 16
      train_seconds: 391.3
      n_train: 8192
      world:
        world_version: null
        world_preset: null
        world_seed: null
        world_config_sha256: null
      model:
        backbone: small
        channels:
        - 32
        - 48
        - 64
        - 64
        heads: 8
        dim: 128
        aerial_px: 64
        pano_hw:
        - 32
        - 128
      loss: binomial
      parameters: 358216
      torch: 2.13.0+cpu
      final_validation:
        val_loss: 0.0067
        val_pos_r1: 0.3633
        val_pos_r5: 0.7148
        val_pos_sim: 0.8181
        val_semi_r1: 0.043
        val_semi_r5: 0.1875
        val_semi_sim: 0.5007
      retrieval_command: wag eval-retrieval wag/checkpoints/seen-city-baseline.pt wag/checkpoints/seen-city-trinomial.pt (test region
        of the default Chicago world, 500 queries of each kind, query seed 0)
      retrieval_test_region:
        positive:
          hit_rate: 0.278
          median_rank: 3.0
          n_database: 2304
          n_queries: 500
          recall_1: 0.276
          recall_10: 0.728
          recall_1pct: 0.892
          recall_5: 0.566
        semi_positive:
          hit_rate: 0.04
          median_rank: 148.5
          n_database: 2304
          n_queries: 500
          recall_1: 0.03
          recall_10: 0.146
          recall_1pct: 0.228
          recall_5: 0.094
  - id: ckpt-seen-city-trinomial
    kind: checkpoint
    description: 'The seen-city reference (retired from the experiments): the trinomial network trained on the
      default Chicago world itself (seed 0, its train and val regions), as shipped before the unseen-worlds
      protocol. On seed 0 it recognises a city it has seen; on any other seed it fails (issue 18). Runs with it
      on seed 0 need --allow-train-world; wag diagnose compares it with the shipped networks.'
    source: Trained in this repository on the synthetic world (no external data or weights).
    license: Same as wag.
    layout: 'wag/checkpoints/seen-city-trinomial.pt: torch.save dict (format wag-siamese v1: model_config, state_dict, payload_sha256,
      meta)'
    root: repo
    required: false
    command: 'git checkout 225f58f && make checkpoints  # the commit that trained it; then rename to
      seen-city-trinomial.pt'
    used_by:
    - wag.nn.load_checkpoint
    - wag embed
    - wag eval-retrieval
    - experiments
    - notebooks
    files:
    - path: wag/checkpoints/seen-city-trinomial.pt
      sha256: 57c4fbb8e2b5f2f1ac313dc4535941771c2ded660c7b4567eca642a17c708d3d
      size: 1453813
    extra:
      preset: trinomial
      epochs: 6
      epochs_total: 22
      train_seconds: 530.3
      n_train: 8192
      world:
        world_version: wag-world-1.1
        world_preset: chicago
        world_seed: 0
        world_config_sha256: cf7699307b28cab8c74ea61c452aa49fc256832c2e1a7e9df219acd8eeb4ee86
      model:
        backbone: small
        channels:
        - 32
        - 48
        - 64
        - 64
        heads: 8
        dim: 128
        aerial_px: 64
        pano_hw:
        - 32
        - 128
      loss: trinomial
      parameters: 358216
      torch: 2.13.0+cpu
      final_validation:
        val_loss: 0.024
        val_pos_r1: 0.2871
        val_pos_r5: 0.6348
        val_pos_sim: 0.8547
        val_semi_r1: 0.0742
        val_semi_r5: 0.2344
        val_semi_sim: 0.7768
      retrieval_command: wag eval-retrieval wag/checkpoints/seen-city-baseline.pt wag/checkpoints/seen-city-trinomial.pt (test region
        of the default Chicago world, 500 queries of each kind, query seed 0)
      retrieval_test_region:
        positive:
          hit_rate: 0.212
          median_rank: 4.0
          n_database: 2304
          n_queries: 500
          recall_1: 0.202
          recall_10: 0.636
          recall_1pct: 0.79
          recall_5: 0.514
        semi_positive:
          hit_rate: 0.074
          median_rank: 66.0
          n_database: 2304
          n_queries: 500
          recall_1: 0.054
          recall_10: 0.2
          recall_1pct: 0.316
          recall_5: 0.12
  - id: reference-galleries
    kind: reference
    description: Reference galleries of the synthetic worlds, the two experiment cities and the three training
      styles (overview with route and held-out regions, a zoomed district, eight aerial/panorama pairs), shown in
      the README.
    source: Rendered from the synthetic worlds (generator wag-world-1.1, seed 0) by `wag world gallery`.
    license: Same as the repository (MIT); generated, no third-party imagery.
    layout: docs/gallery_<preset>.png
    root: repo
    required: true
    command: make galleries
    used_by:
    - README.md
    files:
    - path: docs/gallery_chicago.png
      sha256: ba742d20b2f20540b1e075cb4b2e5910bfa363456fb95e8ddb7a8eab3330823f
      size: 212521
    - path: docs/gallery_singapore.png
      sha256: 7e1954a5f0bcf888ee5851a877076004e81355400a9c6e7d4c937fad77a5c72b
      size: 237384
    - path: docs/gallery_manhattan.png
      sha256: 79bc5600bca6af1e82236e1500f85668c6fad848cc1a52a1f0688e99d0e9cbdb
      size: 207131
    - path: docs/gallery_seattle.png
      sha256: 5a350aa9993d08d5812c14a4ca3729254842f9f8e63a8216a40f7327b0dde924
      size: 225152
    - path: docs/gallery_sanfrancisco.png
      sha256: 4fb40c584c29a1f884eb6a72f4d5db06c50e35e28c3aa4ce30c964bb4e4e46cd
      size: 210820
  - id: ckpt-baseline
    kind: checkpoint
    description: 'Siamese network (SAFA-style, small CPU backbone) trained from scratch with the binomial loss on
      positive pairs of 32 synthetic Chicago worlds (seeds 1000-1031, difficulty 0.6-1.4, one fresh aerial and ground
      capture per sample), validated on worlds 1900-1901: never on an experiment world (seed < 1000) (the paper''s
      VIGOR network without trinomial training).'
    source: Trained in this repository on the synthetic world (no external data or weights).
    license: Same as wag.
    layout: 'wag/checkpoints/baseline.pt: torch.save dict (format wag-siamese v1: model_config, state_dict, payload_sha256,
      meta)'
    root: repo
    required: true
    command: 'make checkpoints  # = wag train baseline --out runs/train/baseline --export wag/checkpoints/baseline.pt'
    used_by:
    - wag.nn.load_checkpoint
    - wag embed
    - wag eval-retrieval
    - experiments
    - notebooks
    files:
    - path: wag/checkpoints/baseline.pt
      sha256: ba6927d8bd2dddedea726f8193836fec710441dba1f5c1e98452dcd10bc1a90c
      size: 1465397
    extra:
      preset: baseline
      epochs: 16
      epochs_total: 16
      train_seconds: 1403.3
      n_train: 16384
      model:
        backbone: small
        channels:
        - 32
        - 48
        - 64
        - 64
        heads: 8
        dim: 128
        aerial_px: 64
        pano_hw:
        - 32
        - 128
      loss: binomial
      parameters: 358216
      torch: 2.13.0+cpu
      final_validation:
        val_loss: 0.0075
        val_pos_r1: 0.3242
        val_pos_r5: 0.6934
        val_pos_sim: 0.8215
        val_semi_r1: 0.041
        val_semi_r5: 0.1621
        val_semi_sim: 0.5639
      train_worlds:
      - preset: chicago
        seed: 1000
      - preset: chicago
        seed: 1001
      - preset: chicago
        seed: 1002
      - preset: chicago
        seed: 1003
      - preset: chicago
        seed: 1004
      - preset: chicago
        seed: 1005
      - preset: chicago
        seed: 1006
      - preset: chicago
        seed: 1007
      - preset: chicago
        seed: 1008
      - preset: chicago
        seed: 1009
      - preset: chicago
        seed: 1010
      - preset: chicago
        seed: 1011
      - preset: chicago
        seed: 1012
      - preset: chicago
        seed: 1013
      - preset: chicago
        seed: 1014
      - preset: chicago
        seed: 1015
      - preset: chicago
        seed: 1016
      - preset: chicago
        seed: 1017
      - preset: chicago
        seed: 1018
      - preset: chicago
        seed: 1019
      - preset: chicago
        seed: 1020
      - preset: chicago
        seed: 1021
      - preset: chicago
        seed: 1022
      - preset: chicago
        seed: 1023
      - preset: chicago
        seed: 1024
      - preset: chicago
        seed: 1025
      - preset: chicago
        seed: 1026
      - preset: chicago
        seed: 1027
      - preset: chicago
        seed: 1028
      - preset: chicago
        seed: 1029
      - preset: chicago
        seed: 1030
      - preset: chicago
        seed: 1031
      val_worlds:
      - preset: chicago
        seed: 1900
      - preset: chicago
        seed: 1901
      retrieval_command: wag eval-retrieval wag/checkpoints/baseline.pt wag/checkpoints/trinomial.pt wag/checkpoints/triplet.pt
        wag/checkpoints/infonce.pt (test region of the default Chicago world, unseen by the networks, 500 queries
        of each kind, query seed 0)
      retrieval_test_region:
        positive:
          hit_rate: 0.3
          median_rank: 2.0
          n_database: 2304
          n_queries: 500
          recall_1: 0.296
          recall_10: 0.734
          recall_1pct: 0.888
          recall_5: 0.604
        semi_positive:
          hit_rate: 0.038
          median_rank: 120.5
          n_database: 2304
          n_queries: 500
          recall_1: 0.026
          recall_10: 0.122
          recall_1pct: 0.226
          recall_5: 0.088
  - id: ckpt-trinomial
    kind: checkpoint
    description: 'The baseline network trained further with the trinomial loss (paper Eq. 1-2, Table loss_params)
      on positive and semi-positive pairs of the same training worlds: WAG''s network. Serves Chicago and Singapore,
      as in the paper.'
    source: Trained in this repository on the synthetic world (no external data or weights).
    license: Same as wag.
    layout: 'wag/checkpoints/trinomial.pt: torch.save dict (format wag-siamese v1: model_config, state_dict, payload_sha256,
      meta)'
    root: repo
    required: true
    command: 'make checkpoints  # = wag train trinomial --out runs/train/trinomial --set init=wag/checkpoints/baseline.pt
      --export wag/checkpoints/trinomial.pt'
    used_by:
    - wag.nn.load_checkpoint
    - wag embed
    - wag eval-retrieval
    - experiments
    - notebooks
    files:
    - path: wag/checkpoints/trinomial.pt
      sha256: 92233790991e2e55808659459f16ec04d2a497b6106cdd57887edbb6e5ec554e
      size: 1463605
    extra:
      preset: trinomial
      epochs: 6
      epochs_total: 22
      train_seconds: 445.0
      n_train: 16384
      model:
        backbone: small
        channels:
        - 32
        - 48
        - 64
        - 64
        heads: 8
        dim: 128
        aerial_px: 64
        pano_hw:
        - 32
        - 128
      loss: trinomial
      parameters: 358216
      torch: 2.13.0+cpu
      final_validation:
        val_loss: 0.0292
        val_pos_r1: 0.2305
        val_pos_r5: 0.5234
        val_pos_sim: 0.8704
        val_semi_r1: 0.0625
        val_semi_r5: 0.1914
        val_semi_sim: 0.8169
      train_worlds:
      - preset: chicago
        seed: 1000
      - preset: chicago
        seed: 1001
      - preset: chicago
        seed: 1002
      - preset: chicago
        seed: 1003
      - preset: chicago
        seed: 1004
      - preset: chicago
        seed: 1005
      - preset: chicago
        seed: 1006
      - preset: chicago
        seed: 1007
      - preset: chicago
        seed: 1008
      - preset: chicago
        seed: 1009
      - preset: chicago
        seed: 1010
      - preset: chicago
        seed: 1011
      - preset: chicago
        seed: 1012
      - preset: chicago
        seed: 1013
      - preset: chicago
        seed: 1014
      - preset: chicago
        seed: 1015
      - preset: chicago
        seed: 1016
      - preset: chicago
        seed: 1017
      - preset: chicago
        seed: 1018
      - preset: chicago
        seed: 1019
      - preset: chicago
        seed: 1020
      - preset: chicago
        seed: 1021
      - preset: chicago
        seed: 1022
      - preset: chicago
        seed: 1023
      - preset: chicago
        seed: 1024
      - preset: chicago
        seed: 1025
      - preset: chicago
        seed: 1026
      - preset: chicago
        seed: 1027
      - preset: chicago
        seed: 1028
      - preset: chicago
        seed: 1029
      - preset: chicago
        seed: 1030
      - preset: chicago
        seed: 1031
      val_worlds:
      - preset: chicago
        seed: 1900
      - preset: chicago
        seed: 1901
      retrieval_command: wag eval-retrieval wag/checkpoints/baseline.pt wag/checkpoints/trinomial.pt wag/checkpoints/triplet.pt
        wag/checkpoints/infonce.pt (test region of the default Chicago world, unseen by the networks, 500 queries
        of each kind, query seed 0)
      retrieval_test_region:
        positive:
          hit_rate: 0.162
          median_rank: 6.0
          n_database: 2304
          n_queries: 500
          recall_1: 0.158
          recall_10: 0.578
          recall_1pct: 0.72
          recall_5: 0.444
        semi_positive:
          hit_rate: 0.054
          median_rank: 55.5
          n_database: 2304
          n_queries: 500
          recall_1: 0.04
          recall_10: 0.192
          recall_1pct: 0.32
          recall_5: 0.132
  - id: ckpt-triplet
    kind: checkpoint
    description: The loss ablation's soft-margin triplet network (VIGOR's loss), fine-tuned from the baseline on the
      trinomial schedule and the same training worlds.
    source: Trained in this repository on the synthetic world (no external data or weights).
    license: Same as wag.
    layout: 'wag/checkpoints/triplet.pt: torch.save dict (format wag-siamese v1: model_config, state_dict, payload_sha256,
      meta)'
    root: repo
    required: true
    command: 'make checkpoints  # = wag train triplet --out runs/train/triplet --set init=wag/checkpoints/baseline.pt
      --export wag/checkpoints/triplet.pt'
    used_by:
    - wag.nn.load_checkpoint
    - wag embed
    - wag eval-retrieval
    - experiments
    - notebooks
    files:
    - path: wag/checkpoints/triplet.pt
      sha256: dd17561d6f5086ff6fabaa66c290ad1774773f28cc4e014a1affac676d9f99a4
      size: 1463605
    extra:
      preset: triplet
      epochs: 6
      epochs_total: 22
      train_seconds: 431.7
      n_train: 16384
      model:
        backbone: small
        channels:
        - 32
        - 48
        - 64
        - 64
        heads: 8
        dim: 128
        aerial_px: 64
        pano_hw:
        - 32
        - 128
      loss: triplet
      parameters: 358216
      torch: 2.13.0+cpu
      final_validation:
        val_loss: 0.0255
        val_pos_r1: 0.332
        val_pos_r5: 0.6934
        val_pos_sim: 0.8118
        val_semi_r1: 0.041
        val_semi_r5: 0.1465
        val_semi_sim: 0.5388
      train_worlds:
      - preset: chicago
        seed: 1000
      - preset: chicago
        seed: 1001
      - preset: chicago
        seed: 1002
      - preset: chicago
        seed: 1003
      - preset: chicago
        seed: 1004
      - preset: chicago
        seed: 1005
      - preset: chicago
        seed: 1006
      - preset: chicago
        seed: 1007
      - preset: chicago
        seed: 1008
      - preset: chicago
        seed: 1009
      - preset: chicago
        seed: 1010
      - preset: chicago
        seed: 1011
      - preset: chicago
        seed: 1012
      - preset: chicago
        seed: 1013
      - preset: chicago
        seed: 1014
      - preset: chicago
        seed: 1015
      - preset: chicago
        seed: 1016
      - preset: chicago
        seed: 1017
      - preset: chicago
        seed: 1018
      - preset: chicago
        seed: 1019
      - preset: chicago
        seed: 1020
      - preset: chicago
        seed: 1021
      - preset: chicago
        seed: 1022
      - preset: chicago
        seed: 1023
      - preset: chicago
        seed: 1024
      - preset: chicago
        seed: 1025
      - preset: chicago
        seed: 1026
      - preset: chicago
        seed: 1027
      - preset: chicago
        seed: 1028
      - preset: chicago
        seed: 1029
      - preset: chicago
        seed: 1030
      - preset: chicago
        seed: 1031
      val_worlds:
      - preset: chicago
        seed: 1900
      - preset: chicago
        seed: 1901
      retrieval_command: wag eval-retrieval wag/checkpoints/baseline.pt wag/checkpoints/trinomial.pt wag/checkpoints/triplet.pt
        wag/checkpoints/infonce.pt (test region of the default Chicago world, unseen by the networks, 500 queries
        of each kind, query seed 0)
      retrieval_test_region:
        positive:
          hit_rate: 0.312
          median_rank: 2.0
          n_database: 2304
          n_queries: 500
          recall_1: 0.308
          recall_10: 0.754
          recall_1pct: 0.898
          recall_5: 0.612
        semi_positive:
          hit_rate: 0.034
          median_rank: 133.0
          n_database: 2304
          n_queries: 500
          recall_1: 0.024
          recall_10: 0.13
          recall_1pct: 0.216
          recall_5: 0.082
  - id: ckpt-infonce
    kind: checkpoint
    description: The loss ablation's InfoNCE network, fine-tuned from the baseline on the trinomial schedule and the
      same training worlds.
    source: Trained in this repository on the synthetic world (no external data or weights).
    license: Same as wag.
    layout: 'wag/checkpoints/infonce.pt: torch.save dict (format wag-siamese v1: model_config, state_dict, payload_sha256,
      meta)'
    root: repo
    required: true
    command: 'make checkpoints  # = wag train infonce --out runs/train/infonce --set init=wag/checkpoints/baseline.pt
      --export wag/checkpoints/infonce.pt'
    used_by:
    - wag.nn.load_checkpoint
    - wag embed
    - wag eval-retrieval
    - experiments
    - notebooks
    files:
    - path: wag/checkpoints/infonce.pt
      sha256: 9e05b2c9b04483872d464c0bc3a93c3af92e50940ddf4d8fec8f0dfc1b5aa57a
      size: 1463605
    extra:
      preset: infonce
      epochs: 6
      epochs_total: 22
      train_seconds: 738.9
      n_train: 16384
      model:
        backbone: small
        channels:
        - 32
        - 48
        - 64
        - 64
        heads: 8
        dim: 128
        aerial_px: 64
        pano_hw:
        - 32
        - 128
      loss: infonce
      parameters: 358216
      torch: 2.13.0+cpu
      final_validation:
        val_loss: 0.8315
        val_pos_r1: 0.332
        val_pos_r5: 0.7012
        val_pos_sim: 0.8005
        val_semi_r1: 0.0312
        val_semi_r5: 0.1484
        val_semi_sim: 0.4819
      train_worlds:
      - preset: chicago
        seed: 1000
      - preset: chicago
        seed: 1001
      - preset: chicago
        seed: 1002
      - preset: chicago
        seed: 1003
      - preset: chicago
        seed: 1004
      - preset: chicago
        seed: 1005
      - preset: chicago
        seed: 1006
      - preset: chicago
        seed: 1007
      - preset: chicago
        seed: 1008
      - preset: chicago
        seed: 1009
      - preset: chicago
        seed: 1010
      - preset: chicago
        seed: 1011
      - preset: chicago
        seed: 1012
      - preset: chicago
        seed: 1013
      - preset: chicago
        seed: 1014
      - preset: chicago
        seed: 1015
      - preset: chicago
        seed: 1016
      - preset: chicago
        seed: 1017
      - preset: chicago
        seed: 1018
      - preset: chicago
        seed: 1019
      - preset: chicago
        seed: 1020
      - preset: chicago
        seed: 1021
      - preset: chicago
        seed: 1022
      - preset: chicago
        seed: 1023
      - preset: chicago
        seed: 1024
      - preset: chicago
        seed: 1025
      - preset: chicago
        seed: 1026
      - preset: chicago
        seed: 1027
      - preset: chicago
        seed: 1028
      - preset: chicago
        seed: 1029
      - preset: chicago
        seed: 1030
      - preset: chicago
        seed: 1031
      val_worlds:
      - preset: chicago
        seed: 1900
      - preset: chicago
        seed: 1901
      retrieval_command: wag eval-retrieval wag/checkpoints/baseline.pt wag/checkpoints/trinomial.pt wag/checkpoints/triplet.pt
        wag/checkpoints/infonce.pt (test region of the default Chicago world, unseen by the networks, 500 queries
        of each kind, query seed 0)
      retrieval_test_region:
        positive:
          hit_rate: 0.312
          median_rank: 2.0
          n_database: 2304
          n_queries: 500
          recall_1: 0.308
          recall_10: 0.742
          recall_1pct: 0.894
          recall_5: 0.624
        semi_positive:
          hit_rate: 0.044
          median_rank: 144.5
          n_database: 2304
          n_queries: 500
          recall_1: 0.03
          recall_10: 0.12
          recall_1pct: 0.202
          recall_5: 0.088
  - id: measurement-fits
    kind: checkpoint
    description: 'Maximum-likelihood measurement-model parameters of the shipped networks on 600 validation pairs
      (positive and semi-positive) of their validation worlds (never an experiment world): beta of the exponential
      model (Eq. 3) and sigma of the Gaussian (Eq. 4; the paper sets 0.1). Chicago''s pair on Chicago seeds 1900-1901
      (baseline beta 1.313, trinomial sigma 0.0913); the multi-style pairs on world 1900 of each of their styles (multi-baseline
      beta 1.467, multi-trinomial sigma 0.0932; cross-baseline beta 1.306, cross-trinomial sigma 0.1051); the seen-city
      networks on the default world''s validation region (beta 1.27, sigma 0.112). Keyed by checkpoint sha256; a retrained
      network''s fit replaces its predecessor''s.'
    source: Fitted in this repository by `wag fit-measurement` on each network's validation worlds.
    license: Same as the repository (MIT).
    layout: 'wag/system/measurement_fits.json: checkpoint sha256 -> {beta, sigma, n_pairs, worlds, world_key,
      ...}'
    root: repo
    required: true
    command: make checkpoints
    used_by:
    - wag run
    - wag demo
    - baseline system (beta)
    files:
    - path: wag/system/measurement_fits.json
      sha256: 482e37d3bb99751fe9cdb9dc0f55e26a589cc99df9ccd21de7fe643cb507f36a
      size: 4991
  - id: reference-styles
    kind: reference
    description: VIGOR's same-area and cross-area protocols on the synthetic city styles (issue 13) - R@1 / R@10 /
      median rank of the shipped networks (Chicago's pair, the four-style pair, the cross-area pair) on the test region
      of every style's unseen world 0 and on all of Singapore, positives and semi-positives; shown in the README.
    source: wag eval-styles over the shipped checkpoints (500 queries of each kind, query seed 0).
    license: Same as the repository (MIT); generated.
    layout: docs/vigor_protocols.md (Markdown table)
    root: repo
    required: true
    command: make table-styles
    used_by:
    - README.md
    - notebooks/04_singapore.ipynb
    files:
    - path: docs/vigor_protocols.md
      sha256: 5c040a714fe8331bc77df84dd465f972cc01dcff63b2fe05c07e8d72da968a18
      size: 1932
  - id: ckpt-multi-baseline
    kind: checkpoint
    description: Siamese network trained from scratch with the binomial loss on positive pairs of 64 synthetic worlds
      of four city styles (manhattan, seattle, sanfrancisco, chicago; seeds 1000-1015 of each, difficulty 0.6-1.4,
      512 pairs a world), validated on world 1900 of each style; never on an experiment world nor on Singapore. Singapore's
      baseline.
    source: Trained in this repository on the synthetic world (no external data or weights).
    license: Same as wag.
    layout: 'wag/checkpoints/multi-baseline.pt: torch.save dict (format wag-siamese v1: model_config, state_dict,
      payload_sha256, meta)'
    root: repo
    required: true
    command: 'make checkpoints STYLES=manhattan,seattle,sanfrancisco,chicago SEEDS=1000-1015 NAME=multi  # = wag train
      baseline --styles manhattan,seattle,sanfrancisco,chicago --world-seeds 1000-1015 --out runs/train/multi-baseline
      --export wag/checkpoints/multi-baseline.pt'
    used_by:
    - wag.nn.load_checkpoint
    - wag embed
    - wag eval-retrieval
    - experiments
    - notebooks
    files:
    - path: wag/checkpoints/multi-baseline.pt
      sha256: 7a3b540593f82901d9caae69aa53394f944569e3e9b4d15f32015539aa6c7353
      size: 1475061
    extra:
      preset: baseline
      epochs: 16
      epochs_total: 16
      train_seconds: 1494.4
      n_train: 32768
      model:
        backbone: small
        channels:
        - 32
        - 48
        - 64
        - 64
        heads: 8
        dim: 128
        aerial_px: 64
        pano_hw:
        - 32
        - 128
      loss: binomial
      parameters: 358216
      torch: 2.13.0+cpu
      final_validation:
        val_loss: 0.0051
        val_pos_r1: 0.4941
        val_pos_r5: 0.875
        val_pos_sim: 0.8559
        val_semi_r1: 0.0996
        val_semi_r5: 0.3262
        val_semi_sim: 0.6277
      train_worlds:
      - preset: manhattan
        seed: 1000
      - preset: manhattan
        seed: 1001
      - preset: manhattan
        seed: 1002
      - preset: manhattan
        seed: 1003
      - preset: manhattan
        seed: 1004
      - preset: manhattan
        seed: 1005
      - preset: manhattan
        seed: 1006
      - preset: manhattan
        seed: 1007
      - preset: manhattan
        seed: 1008
      - preset: manhattan
        seed: 1009
      - preset: manhattan
        seed: 1010
      - preset: manhattan
        seed: 1011
      - preset: manhattan
        seed: 1012
      - preset: manhattan
        seed: 1013
      - preset: manhattan
        seed: 1014
      - preset: manhattan
        seed: 1015
      - preset: seattle
        seed: 1000
      - preset: seattle
        seed: 1001
      - preset: seattle
        seed: 1002
      - preset: seattle
        seed: 1003
      - preset: seattle
        seed: 1004
      - preset: seattle
        seed: 1005
      - preset: seattle
        seed: 1006
      - preset: seattle
        seed: 1007
      - preset: seattle
        seed: 1008
      - preset: seattle
        seed: 1009
      - preset: seattle
        seed: 1010
      - preset: seattle
        seed: 1011
      - preset: seattle
        seed: 1012
      - preset: seattle
        seed: 1013
      - preset: seattle
        seed: 1014
      - preset: seattle
        seed: 1015
      - preset: sanfrancisco
        seed: 1000
      - preset: sanfrancisco
        seed: 1001
      - preset: sanfrancisco
        seed: 1002
      - preset: sanfrancisco
        seed: 1003
      - preset: sanfrancisco
        seed: 1004
      - preset: sanfrancisco
        seed: 1005
      - preset: sanfrancisco
        seed: 1006
      - preset: sanfrancisco
        seed: 1007
      - preset: sanfrancisco
        seed: 1008
      - preset: sanfrancisco
        seed: 1009
      - preset: sanfrancisco
        seed: 1010
      - preset: sanfrancisco
        seed: 1011
      - preset: sanfrancisco
        seed: 1012
      - preset: sanfrancisco
        seed: 1013
      - preset: sanfrancisco
        seed: 1014
      - preset: sanfrancisco
        seed: 1015
      - preset: chicago
        seed: 1000
      - preset: chicago
        seed: 1001
      - preset: chicago
        seed: 1002
      - preset: chicago
        seed: 1003
      - preset: chicago
        seed: 1004
      - preset: chicago
        seed: 1005
      - preset: chicago
        seed: 1006
      - preset: chicago
        seed: 1007
      - preset: chicago
        seed: 1008
      - preset: chicago
        seed: 1009
      - preset: chicago
        seed: 1010
      - preset: chicago
        seed: 1011
      - preset: chicago
        seed: 1012
      - preset: chicago
        seed: 1013
      - preset: chicago
        seed: 1014
      - preset: chicago
        seed: 1015
      val_worlds:
      - preset: manhattan
        seed: 1900
      - preset: seattle
        seed: 1900
      - preset: sanfrancisco
        seed: 1900
      - preset: chicago
        seed: 1900
      retrieval_command: wag eval-styles wag/checkpoints/multi-baseline.pt (the test region of every style's world
        0 and all of Singapore, 500 queries of each kind, query seed 0; docs/vigor_protocols.md)
      retrieval_styles:
        chicago:
          protocol: same-area
          positive:
            recall_1: 0.284
            recall_10: 0.688
            median_rank: 3.0
          semi_positive:
            recall_1: 0.024
            recall_10: 0.108
            median_rank: 116.0
        manhattan:
          protocol: same-area
          positive:
            recall_1: 0.336
            recall_10: 0.762
            median_rank: 2.0
          semi_positive:
            recall_1: 0.018
            recall_10: 0.13
            median_rank: 96.0
        sanfrancisco:
          protocol: same-area
          positive:
            recall_1: 0.244
            recall_10: 0.608
            median_rank: 5.0
          semi_positive:
            recall_1: 0.01
            recall_10: 0.1
            median_rank: 133.0
        seattle:
          protocol: same-area
          positive:
            recall_1: 0.348
            recall_10: 0.748
            median_rank: 2.0
          semi_positive:
            recall_1: 0.052
            recall_10: 0.202
            median_rank: 76.0
        singapore:
          protocol: cross-area
          positive:
            recall_1: 0.25
            recall_10: 0.69
            median_rank: 4.0
          semi_positive:
            recall_1: 0.036
            recall_10: 0.198
            median_rank: 36.0
  - id: ckpt-multi-trinomial
    kind: checkpoint
    description: 'multi-baseline trained further with the trinomial loss (paper Eq. 1-2) on positive and semi-positive
      pairs of the same four-style worlds: WAG''s network in Singapore.'
    source: Trained in this repository on the synthetic world (no external data or weights).
    license: Same as wag.
    layout: 'wag/checkpoints/multi-trinomial.pt: torch.save dict (format wag-siamese v1: model_config, state_dict,
      payload_sha256, meta)'
    root: repo
    required: true
    command: 'make checkpoints STYLES=manhattan,seattle,sanfrancisco,chicago SEEDS=1000-1015 NAME=multi  # = wag train
      trinomial --styles manhattan,seattle,sanfrancisco,chicago --world-seeds 1000-1015 --out runs/train/multi-trinomial
      --set init=wag/checkpoints/multi-baseline.pt --export wag/checkpoints/multi-trinomial.pt'
    used_by:
    - wag.nn.load_checkpoint
    - wag embed
    - wag eval-retrieval
    - experiments
    - notebooks
    files:
    - path: wag/checkpoints/multi-trinomial.pt
      sha256: 077c9de35016b8b751a46a2b5f36bb42b91dc6f176600b196cd21a5f2d878874
      size: 1474037
    extra:
      preset: trinomial
      epochs: 6
      epochs_total: 22
      train_seconds: 657.9
      n_train: 32768
      model:
        backbone: small
        channels:
        - 32
        - 48
        - 64
        - 64
        heads: 8
        dim: 128
        aerial_px: 64
        pano_hw:
        - 32
        - 128
      loss: trinomial
      parameters: 358216
      torch: 2.13.0+cpu
      final_validation:
        val_loss: 0.0183
        val_pos_r1: 0.3145
        val_pos_r5: 0.707
        val_pos_sim: 0.8962
        val_semi_r1: 0.123
        val_semi_r5: 0.3887
        val_semi_sim: 0.8424
      train_worlds:
      - preset: manhattan
        seed: 1000
      - preset: manhattan
        seed: 1001
      - preset: manhattan
        seed: 1002
      - preset: manhattan
        seed: 1003
      - preset: manhattan
        seed: 1004
      - preset: manhattan
        seed: 1005
      - preset: manhattan
        seed: 1006
      - preset: manhattan
        seed: 1007
      - preset: manhattan
        seed: 1008
      - preset: manhattan
        seed: 1009
      - preset: manhattan
        seed: 1010
      - preset: manhattan
        seed: 1011
      - preset: manhattan
        seed: 1012
      - preset: manhattan
        seed: 1013
      - preset: manhattan
        seed: 1014
      - preset: manhattan
        seed: 1015
      - preset: seattle
        seed: 1000
      - preset: seattle
        seed: 1001
      - preset: seattle
        seed: 1002
      - preset: seattle
        seed: 1003
      - preset: seattle
        seed: 1004
      - preset: seattle
        seed: 1005
      - preset: seattle
        seed: 1006
      - preset: seattle
        seed: 1007
      - preset: seattle
        seed: 1008
      - preset: seattle
        seed: 1009
      - preset: seattle
        seed: 1010
      - preset: seattle
        seed: 1011
      - preset: seattle
        seed: 1012
      - preset: seattle
        seed: 1013
      - preset: seattle
        seed: 1014
      - preset: seattle
        seed: 1015
      - preset: sanfrancisco
        seed: 1000
      - preset: sanfrancisco
        seed: 1001
      - preset: sanfrancisco
        seed: 1002
      - preset: sanfrancisco
        seed: 1003
      - preset: sanfrancisco
        seed: 1004
      - preset: sanfrancisco
        seed: 1005
      - preset: sanfrancisco
        seed: 1006
      - preset: sanfrancisco
        seed: 1007
      - preset: sanfrancisco
        seed: 1008
      - preset: sanfrancisco
        seed: 1009
      - preset: sanfrancisco
        seed: 1010
      - preset: sanfrancisco
        seed: 1011
      - preset: sanfrancisco
        seed: 1012
      - preset: sanfrancisco
        seed: 1013
      - preset: sanfrancisco
        seed: 1014
      - preset: sanfrancisco
        seed: 1015
      - preset: chicago
        seed: 1000
      - preset: chicago
        seed: 1001
      - preset: chicago
        seed: 1002
      - preset: chicago
        seed: 1003
      - preset: chicago
        seed: 1004
      - preset: chicago
        seed: 1005
      - preset: chicago
        seed: 1006
      - preset: chicago
        seed: 1007
      - preset: chicago
        seed: 1008
      - preset: chicago
        seed: 1009
      - preset: chicago
        seed: 1010
      - preset: chicago
        seed: 1011
      - preset: chicago
        seed: 1012
      - preset: chicago
        seed: 1013
      - preset: chicago
        seed: 1014
      - preset: chicago
        seed: 1015
      val_worlds:
      - preset: manhattan
        seed: 1900
      - preset: seattle
        seed: 1900
      - preset: sanfrancisco
        seed: 1900
      - preset: chicago
        seed: 1900
      retrieval_command: wag eval-styles wag/checkpoints/multi-trinomial.pt (the test region of every style's world
        0 and all of Singapore, 500 queries of each kind, query seed 0; docs/vigor_protocols.md)
      retrieval_styles:
        chicago:
          protocol: same-area
          positive:
            recall_1: 0.154
            recall_10: 0.474
            median_rank: 11.0
          semi_positive:
            recall_1: 0.024
            recall_10: 0.142
            median_rank: 68.0
        manhattan:
          protocol: same-area
          positive:
            recall_1: 0.166
            recall_10: 0.498
            median_rank: 10.0
          semi_positive:
            recall_1: 0.034
            recall_10: 0.158
            median_rank: 73.0
        sanfrancisco:
          protocol: same-area
          positive:
            recall_1: 0.114
            recall_10: 0.41
            median_rank: 16.0
          semi_positive:
            recall_1: 0.022
            recall_10: 0.138
            median_rank: 71.0
        seattle:
          protocol: same-area
          positive:
            recall_1: 0.16
            recall_10: 0.576
            median_rank: 6.0
          semi_positive:
            recall_1: 0.064
            recall_10: 0.256
            median_rank: 37.0
        singapore:
          protocol: cross-area
          positive:
            recall_1: 0.11
            recall_10: 0.586
            median_rank: 7.0
          semi_positive:
            recall_1: 0.046
            recall_10: 0.27
            median_rank: 30.0
  - id: ckpt-cross-baseline
    kind: checkpoint
    description: 'VIGOR''s cross-area protocol: the binomial network trained on two styles only (manhattan, seattle;
      seeds 1000-1007 of each, 512 pairs a world), validated on world 1900 of each; sanfrancisco, chicago and Singapore
      are unseen styles for it.'
    source: Trained in this repository on the synthetic world (no external data or weights).
    license: Same as wag.
    layout: 'wag/checkpoints/cross-baseline.pt: torch.save dict (format wag-siamese v1: model_config, state_dict,
      payload_sha256, meta)'
    root: repo
    required: true
    command: 'make checkpoints STYLES=manhattan,seattle SEEDS=1000-1007 NAME=cross  # = wag train baseline --styles
      manhattan,seattle --world-seeds 1000-1007 --out runs/train/cross-baseline --export wag/checkpoints/cross-baseline.pt'
    used_by:
    - wag.nn.load_checkpoint
    - wag embed
    - wag eval-retrieval
    - experiments
    - notebooks
    files:
    - path: wag/checkpoints/cross-baseline.pt
      sha256: ecc2faa220c39c94475e7504f6c42dd6101cee6b14ab8f9a9d55cdbfc7da427f
      size: 1461109
    extra:
      preset: baseline
      epochs: 16
      epochs_total: 16
      train_seconds: 399.1
      n_train: 8192
      model:
        backbone: small
        channels:
        - 32
        - 48
        - 64
        - 64
        heads: 8
        dim: 128
        aerial_px: 64
        pano_hw:
        - 32
        - 128
      loss: binomial
      parameters: 358216
      torch: 2.13.0+cpu
      final_validation:
        val_loss: 0.0067
        val_pos_r1: 0.291
        val_pos_r5: 0.627
        val_pos_sim: 0.7888
        val_semi_r1: 0.0352
        val_semi_r5: 0.1484
        val_semi_sim: 0.5492
      train_worlds:
      - preset: manhattan
        seed: 1000
      - preset: manhattan
        seed: 1001
      - preset: manhattan
        seed: 1002
      - preset: manhattan
        seed: 1003
      - preset: manhattan
        seed: 1004
      - preset: manhattan
        seed: 1005
      - preset: manhattan
        seed: 1006
      - preset: manhattan
        seed: 1007
      - preset: seattle
        seed: 1000
      - preset: seattle
        seed: 1001
      - preset: seattle
        seed: 1002
      - preset: seattle
        seed: 1003
      - preset: seattle
        seed: 1004
      - preset: seattle
        seed: 1005
      - preset: seattle
        seed: 1006
      - preset: seattle
        seed: 1007
      val_worlds:
      - preset: manhattan
        seed: 1900
      - preset: seattle
        seed: 1900
      retrieval_command: wag eval-styles wag/checkpoints/cross-baseline.pt (the test region of every style's world
        0 and all of Singapore, 500 queries of each kind, query seed 0; docs/vigor_protocols.md)
      retrieval_styles:
        chicago:
          protocol: cross-area
          positive:
            recall_1: 0.076
            recall_10: 0.306
            median_rank: 28.5
          semi_positive:
            recall_1: 0.016
            recall_10: 0.06
            median_rank: 360.0
        manhattan:
          protocol: same-area
          positive:
            recall_1: 0.13
            recall_10: 0.56
            median_rank: 7.0
          semi_positive:
            recall_1: 0.002
            recall_10: 0.084
            median_rank: 130.0
        sanfrancisco:
          protocol: cross-area
          positive:
            recall_1: 0.024
            recall_10: 0.204
            median_rank: 55.5
          semi_positive:
            recall_1: 0.002
            recall_10: 0.032
            median_rank: 367.5
        seattle:
          protocol: same-area
          positive:
            recall_1: 0.268
            recall_10: 0.672
            median_rank: 4.0
          semi_positive:
            recall_1: 0.018
            recall_10: 0.12
            median_rank: 132.5
        singapore:
          protocol: cross-area
          positive:
            recall_1: 0.218
            recall_10: 0.766
            median_rank: 3.0
          semi_positive:
            recall_1: 0.024
            recall_10: 0.146
            median_rank: 47.0
  - id: ckpt-cross-trinomial
    kind: checkpoint
    description: cross-baseline trained further with the trinomial loss on the same two styles (VIGOR's cross-area
      protocol).
    source: Trained in this repository on the synthetic world (no external data or weights).
    license: Same as wag.
    layout: 'wag/checkpoints/cross-trinomial.pt: torch.save dict (format wag-siamese v1: model_config, state_dict,
      payload_sha256, meta)'
    root: repo
    required: true
    command: 'make checkpoints STYLES=manhattan,seattle SEEDS=1000-1007 NAME=cross  # = wag train trinomial --styles
      manhattan,seattle --world-seeds 1000-1007 --out runs/train/cross-trinomial --set init=wag/checkpoints/cross-baseline.pt
      --export wag/checkpoints/cross-trinomial.pt'
    used_by:
    - wag.nn.load_checkpoint
    - wag embed
    - wag eval-retrieval
    - experiments
    - notebooks
    files:
    - path: wag/checkpoints/cross-trinomial.pt
      sha256: de29c91c9a41f3c0ef2aadba730ffdf659c84c3c7bc51a8c7017d655817ec063
      size: 1459125
    extra:
      preset: trinomial
      epochs: 6
      epochs_total: 22
      train_seconds: 184.4
      n_train: 8192
      model:
        backbone: small
        channels:
        - 32
        - 48
        - 64
        - 64
        heads: 8
        dim: 128
        aerial_px: 64
        pano_hw:
        - 32
        - 128
      loss: trinomial
      parameters: 358216
      torch: 2.13.0+cpu
      final_validation:
        val_loss: 0.0241
        val_pos_r1: 0.2148
        val_pos_r5: 0.5527
        val_pos_sim: 0.845
        val_semi_r1: 0.0469
        val_semi_r5: 0.2109
        val_semi_sim: 0.7825
      train_worlds:
      - preset: manhattan
        seed: 1000
      - preset: manhattan
        seed: 1001
      - preset: manhattan
        seed: 1002
      - preset: manhattan
        seed: 1003
      - preset: manhattan
        seed: 1004
      - preset: manhattan
        seed: 1005
      - preset: manhattan
        seed: 1006
      - preset: manhattan
        seed: 1007
      - preset: seattle
        seed: 1000
      - preset: seattle
        seed: 1001
      - preset: seattle
        seed: 1002
      - preset: seattle
        seed: 1003
      - preset: seattle
        seed: 1004
      - preset: seattle
        seed: 1005
      - preset: seattle
        seed: 1006
      - preset: seattle
        seed: 1007
      val_worlds:
      - preset: manhattan
        seed: 1900
      - preset: seattle
        seed: 1900
      retrieval_command: wag eval-styles wag/checkpoints/cross-trinomial.pt (the test region of every style's world
        0 and all of Singapore, 500 queries of each kind, query seed 0; docs/vigor_protocols.md)
      retrieval_styles:
        chicago:
          protocol: cross-area
          positive:
            recall_1: 0.05
            recall_10: 0.222
            median_rank: 60.0
          semi_positive:
            recall_1: 0.0
            recall_10: 0.068
            median_rank: 234.5
        manhattan:
          protocol: same-area
          positive:
            recall_1: 0.104
            recall_10: 0.462
            median_rank: 12.5
          semi_positive:
            recall_1: 0.01
            recall_10: 0.116
            median_rank: 91.0
        sanfrancisco:
          protocol: cross-area
          positive:
            recall_1: 0.022
            recall_10: 0.134
            median_rank: 104.5
          semi_positive:
            recall_1: 0.002
            recall_10: 0.038
            median_rank: 259.5
        seattle:
          protocol: same-area
          positive:
            recall_1: 0.174
            recall_10: 0.508
            median_rank: 9.0
          semi_positive:
            recall_1: 0.038
            recall_10: 0.18
            median_rank: 64.0
        singapore:
          protocol: cross-area
          positive:
            recall_1: 0.174
            recall_10: 0.642
            median_rank: 6.0
          semi_positive:
            recall_1: 0.018
            recall_10: 0.224
            median_rank: 30.5
  - id: ckpt-multi-triplet
    kind: checkpoint
    description: 'multi-baseline trained further with the soft-margin triplet loss on the same four-style worlds (the
      schedule of Chicago''s triplet network): the network of Singapore''s fine stage (wag-fine), whose similarity
      peaks at the agent; its fine sigma is fitted on the four styles'' validation worlds.'
    source: Trained in this repository on the synthetic world (no external data or weights).
    license: Same as wag.
    layout: 'wag/checkpoints/multi-triplet.pt: torch.save dict (format wag-siamese v1: model_config, state_dict, payload_sha256,
      meta)'
    root: repo
    required: true
    command: 'make fine-checkpoint  # = wag train triplet --styles manhattan,seattle,sanfrancisco,chicago --world-seeds
      1000-1015 --out runs/train/multi-triplet --set init=multi-baseline --export wag/checkpoints/multi-triplet.pt'
    used_by:
    - wag.nn.load_checkpoint
    - wag embed
    - wag eval-retrieval
    - experiments
    - notebooks
    files:
    - path: wag/checkpoints/multi-triplet.pt
      sha256: 4f2f4683d4909fe0fb26427b135db2239d58e86843c8d23891b2ba0fdfd2d735
      size: 1474037
    extra:
      preset: triplet
      epochs: 6
      epochs_total: 22
      train_seconds: 1061.8
      n_train: 32768
      model:
        backbone: small
        channels:
        - 32
        - 48
        - 64
        - 64
        heads: 8
        dim: 128
        aerial_px: 64
        pano_hw:
        - 32
        - 128
      loss: triplet
      parameters: 358216
      torch: 2.13.0+cpu
      final_validation:
        val_loss: 0.0089
        val_pos_r1: 0.5078
        val_pos_r5: 0.875
        val_pos_sim: 0.8406
        val_semi_r1: 0.0996
        val_semi_r5: 0.3242
        val_semi_sim: 0.5938
      train_worlds:
      - preset: manhattan
        seed: 1000
      - preset: manhattan
        seed: 1001
      - preset: manhattan
        seed: 1002
      - preset: manhattan
        seed: 1003
      - preset: manhattan
        seed: 1004
      - preset: manhattan
        seed: 1005
      - preset: manhattan
        seed: 1006
      - preset: manhattan
        seed: 1007
      - preset: manhattan
        seed: 1008
      - preset: manhattan
        seed: 1009
      - preset: manhattan
        seed: 1010
      - preset: manhattan
        seed: 1011
      - preset: manhattan
        seed: 1012
      - preset: manhattan
        seed: 1013
      - preset: manhattan
        seed: 1014
      - preset: manhattan
        seed: 1015
      - preset: seattle
        seed: 1000
      - preset: seattle
        seed: 1001
      - preset: seattle
        seed: 1002
      - preset: seattle
        seed: 1003
      - preset: seattle
        seed: 1004
      - preset: seattle
        seed: 1005
      - preset: seattle
        seed: 1006
      - preset: seattle
        seed: 1007
      - preset: seattle
        seed: 1008
      - preset: seattle
        seed: 1009
      - preset: seattle
        seed: 1010
      - preset: seattle
        seed: 1011
      - preset: seattle
        seed: 1012
      - preset: seattle
        seed: 1013
      - preset: seattle
        seed: 1014
      - preset: seattle
        seed: 1015
      - preset: sanfrancisco
        seed: 1000
      - preset: sanfrancisco
        seed: 1001
      - preset: sanfrancisco
        seed: 1002
      - preset: sanfrancisco
        seed: 1003
      - preset: sanfrancisco
        seed: 1004
      - preset: sanfrancisco
        seed: 1005
      - preset: sanfrancisco
        seed: 1006
      - preset: sanfrancisco
        seed: 1007
      - preset: sanfrancisco
        seed: 1008
      - preset: sanfrancisco
        seed: 1009
      - preset: sanfrancisco
        seed: 1010
      - preset: sanfrancisco
        seed: 1011
      - preset: sanfrancisco
        seed: 1012
      - preset: sanfrancisco
        seed: 1013
      - preset: sanfrancisco
        seed: 1014
      - preset: sanfrancisco
        seed: 1015
      - preset: chicago
        seed: 1000
      - preset: chicago
        seed: 1001
      - preset: chicago
        seed: 1002
      - preset: chicago
        seed: 1003
      - preset: chicago
        seed: 1004
      - preset: chicago
        seed: 1005
      - preset: chicago
        seed: 1006
      - preset: chicago
        seed: 1007
      - preset: chicago
        seed: 1008
      - preset: chicago
        seed: 1009
      - preset: chicago
        seed: 1010
      - preset: chicago
        seed: 1011
      - preset: chicago
        seed: 1012
      - preset: chicago
        seed: 1013
      - preset: chicago
        seed: 1014
      - preset: chicago
        seed: 1015
      val_worlds:
      - preset: manhattan
        seed: 1900
      - preset: seattle
        seed: 1900
      - preset: sanfrancisco
        seed: 1900
      - preset: chicago
        seed: 1900
      retrieval_command: wag eval-styles wag/checkpoints/multi-triplet.pt (the test region of every style's world
        0 and all of Singapore, 500 queries of each kind, query seed 0; docs/vigor_protocols.md)
  - id: reference-figures
    kind: reference
    description: Reference set of the paper's figures and tables reproduced from the project's own full runs (10 seeds
      per experiment, shipped checkpoints), shown in the README and compared against by readers of the notebooks.
    source: wag figures in full mode over runs/ from `wag run all --system all --seeds 0-9`, published as small palette
      PNGs and Markdown tables.
    license: Same as the repository (MIT); generated, no third-party imagery.
    layout: docs/fig_<paper figure>.png and docs/table_<paper table>.md
    root: repo
    required: true
    command: wag run all --system all --seeds 0-9 --no-rerun && wag figures -o reports --runs-dir runs --no-train
      --publish docs
    used_by:
    - README.md
    - notebooks/
    files:
    - path: docs/fig_bam.png
      sha256: a1683d2137c9be79d30fe89bf8d609fcc060a297626d41f8d23db1a0343d42d9
      size: 293139
    - path: docs/fig_base_meas_model.png
      sha256: ede1bef19bd7e91bd8d63e8901d5147334ca8c3135aaa6ac25f6be13b4b7edcb
      size: 17624
    - path: docs/fig_computation.png
      sha256: 86a8990e9a54454126a884835b0dfdd42a0c093d6b32debfa24aa593e3fe2c3d
      size: 46186
    - path: docs/fig_err_conv.png
      sha256: ee2c0b467c21267856b3b71d2b763734e305c4293d05a3b4a4d3d3d76fd3f23c
      size: 33582
    - path: docs/fig_err_paths.png
      sha256: 6a65101b988df5e5a4d61e1e8aca41b8a347b886bc0e24060b2d50318361bdc8
      size: 76658
    - path: docs/fig_exp_pf.png
      sha256: 624aca1cfeceabe88b71d74dcfc194cb7adb2822245e827058208af4ae558325
      size: 209848
    - path: docs/fig_frontier.png
      sha256: 42f9001d4e66648a5993810ffaabf2393e9da50d3e0a081798704a5ecc05a89b
      size: 35091
    - path: docs/fig_meas_goodness_of_fit.png
      sha256: 47230985efcec0f4d1102c6003f1499fc5bb5689f444ec25ab2a77604c2e10bd
      size: 26111
    - path: docs/fig_mse_conv.png
      sha256: ec033ec17ef40b5851f73bd2e8de00e20a8095614849229ec76ce87a6a1e1ed2
      size: 27982
    - path: docs/fig_offsets.png
      sha256: 02633c101f153c11cc5b1d0bb30984abe6a3686533cfb47af072f5731040eb7c
      size: 50107
    - path: docs/fig_our_meas_model.png
      sha256: df1f2e8273ec5cd2b1a180826fd78eb87ba206f4004034eaa45d9de1ae4ea4e1
      size: 14306
    - path: docs/fig_path.png
      sha256: f95b19e9764ed707d986698f480e4687568f9cb6abc88abd92175d722d8cf077
      size: 168310
    - path: docs/fig_pf_grid.png
      sha256: cdce526c823c4c92019195699ceeb31f0041930f64df8bb75256d9a7cd87057d
      size: 65301
    - path: docs/fig_retrieval_trinomial.png
      sha256: 9313302c768f72d169c997e45b435ac35eaf273e5537103702dfa5d56a91327a
      size: 277914
    - path: docs/fig_scale.png
      sha256: e670fe4f9977e8139f43d170e25f51e1f576ccdf0d62e743ddc1e401ee96b627
      size: 34590
    - path: docs/fig_sensitivity.png
      sha256: c258efeb24b1b5397dd2d991261c4e474520be42334201ac082b50a5f0d5e6bd
      size: 32719
    - path: docs/fig_sing_path.png
      sha256: 9eb9ebeff9f05e2435070606654144c8cc359c394962c280205b5aae0bc13343
      size: 189059
    - path: docs/fig_storage.png
      sha256: 366448c128b6c862144d75e6e0a0c4934e098c2bbb5bf9d95a1a5728b2531236
      size: 25283
    - path: docs/fig_vig_conv.png
      sha256: 1186cec35ae7d5b69542de9d8287808e62156a00304326fce3cbada5d1c1d7ae
      size: 33148
    - path: docs/table_compute.md
      sha256: d552d470834fbf672ef9c75c25154ee25678515afa0944ff7e185bceb4c1091e
      size: 930
    - path: docs/table_frontier.md
      sha256: 6c95bd833b62b0af7a9164d7a9e53a424acedf08ddb5941abc45c7b5e47511fb
      size: 2165
    - path: docs/table_ivf.md
      sha256: 32d9249c687ac03d708f2a71eb75b15d42aee73327c5139625c2727dd80bcc97
      size: 384
    - path: docs/table_measurement_fit.md
      sha256: a6d54fa2e5575c521d21f183ab829a48002d7adce5e355a4083af34c99ec6b1b
      size: 813
    - path: docs/table_offsets.md
      sha256: 0d072253a4516d87c7cb024bfcd6f25942e356a6b0da8c1f777261f7e95968ca
      size: 870
    - path: docs/table_pf_grid.md
      sha256: 2a3c1d3af9ff5ff33fbb5f31d0938201c58fb9911c735eea909ed52edada362e
      size: 710
    - path: docs/table_retrieval.md
      sha256: 90db343f36f865d826c2ef1a6ebef5c1d526d00cf99361a9ff362dccded18f5b
      size: 1259
    - path: docs/table_scale.md
      sha256: e9babb20e16669b41233cb3929da99e3814f9f3172e3607c888de836322756b8
      size: 1580
    - path: docs/table_sensitivity.md
      sha256: 4b3f21205e41a9d0fd0035801006acfc48e5cf9c7d815a0294bf7b1fc8e1fc8b
      size: 1729
    - path: docs/table_sing_acc.md
      sha256: ff5861eed295aa061da984a59e2505bb3db44e0157b7a05bf42ea6922d467430
      size: 824
    - path: docs/table_summary_results.md
      sha256: 650348d37fcf88688db486eea52237489559f1c1b9eeb421de3330fc834ee21e
      size: 1969
