# The data of wag: the real imagery a user supplies, the synthetic worlds, the shipped checkpoints
# and the reference outputs. Each entry says what it is, where it comes from and how to remake it.
#
#   wag data list              every entry, whether it is on disk, and the command that makes it
#   wag data verify [ID ...]   the sha256 and size of every file, or of these entries' files
#
# This index is written by hand. The checksums, the sizes and what the code records of each
# checkpoint (the lists of training and validation worlds, the last validation, the retrieval
# numbers) are in the generated lock named below; `wag data lock ID` remakes an entry's checksums.
# The schema is in wag/data/manifest.py; docs/data.md explains each kind of entry.
#
# Seeds: the experiments run on worlds 0-9 of each city; the networks never see them. They are
# trained on worlds 1000 and up and validated on worlds 1900 and up (`worlds:` of each network).
version: 1
lock: wag/data/manifest.lock.yaml
entries:
  # ---- real imagery (optional: a user who holds it points wag at it; nothing here downloads) ----
  - id: vigor
    kind: real
    description: |
      VIGOR cross-view dataset (Zhu et al., CVPR 2021): aerial images and street panoramas of
      Chicago, NewYork, SanFrancisco and Seattle, with same-area and cross-area splits.
      Trains the network on real imagery (wag train --data vigor --root PATH); VIGOR's Chicago
      also opens as a world (vigor:PATH[:CITY]).
    source: |
      Request access from the authors: https://github.com/Jeff-Zilence/VIGOR (Google Drive, form).
    license: |
      Research use only under the VIGOR authors' terms; imagery (c) Google: do not redistribute.
    layout: |
      $WAG_DATA/VIGOR/<City>/panorama/<id>,<lat>,<lng>,.jpg and
      <City>/satellite/satellite_<lat>_<lng>.png (640 x 640; m/px: NewYork 0.113248,
      Seattle 0.100817, SanFrancisco 0.118141, Chicago 0.111262);
      $WAG_DATA/VIGOR/splits/<City>/{satellite_list.txt, same_area_balanced_train.txt,
      same_area_balanced_test.txt, pano_label_balanced.txt}: 13 fields per line (panorama, then
      4 x (satellite, row offset, column offset)); the panorama stands at row 320 + row offset and
      column 320 - column offset of each aerial image. Any other folder works with --root PATH.
    root: data
    required: false
    command: "unpack VIGOR to $WAG_DATA/VIGOR (or pass --root PATH); wag data verify vigor"
    used_by: [wag train --data vigor, wag.data.vigor.VigorDataset, wag.world.real_vigor.VigorWorld]
    files:  # presence only: the files are the user's copy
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
    extra:
      protocols:
        same: train/test on all four cities
        cross: train NewYork+Seattle, test SanFrancisco+Chicago

  - id: google-tiles-chicago
    kind: real
    description: |
      Google Static Maps satellite tiles of the paper's Chicago grid: 256 x 256 tiles of 60 m
      (15.36 km square), each a 640 x 640 image at zoom 20 (0.111 m/px) centred on its tile and
      cropped to the 60 m footprint when read. Opens as a world with real:chicago.
    source: |
      Google Maps Static API (maptype=satellite), fetched by wag with the user's own API key.
    license: |
      Google Maps Platform Terms of Service (https://cloud.google.com/maps-platform/terms): keep
      Google's attribution, do not redistribute the images, respect the terms' caching limits;
      the user's key and billing account are responsible for the requests (65,536 for the grid).
    layout: |
      $WAG_DATA/real/chicago/tiles/<i>_<j>.png (row i from the north, column j from the west, as
      served); $WAG_DATA/real/chicago/tiles.json (grid, frame, zoom, size, crop box per row,
      provenance, no key).
    root: data
    required: false
    command: >-
      wag data fetch-tiles chicago --key-env GOOGLE_MAPS_KEY [--window I0:I1,J0:J1] [--rate 10]
    used_by: [wag.world.real.RealWorld, wag embed real:chicago, experiments on real imagery]
    files:  # presence only
      - {path: real/chicago/tiles.json, sha256: null, size: null}

  - id: google-tiles-singapore
    kind: real
    description: |
      Google Static Maps satellite tiles of Singapore One-North: 16 x 16 tiles of 90 m (1.44 km
      square), zoom 20 (0.149 m/px, 95.5 m per image), cropped to 90 m when read.
    source: |
      Google Maps Static API (maptype=satellite), fetched by wag with the user's own API key.
    license: |
      Google Maps Platform Terms of Service (https://cloud.google.com/maps-platform/terms);
      do not redistribute.
    layout: "$WAG_DATA/real/singapore/tiles/<i>_<j>.png and tiles.json (as google-tiles-chicago)."
    root: data
    required: false
    command: "wag data fetch-tiles singapore --key-env GOOGLE_MAPS_KEY"
    used_by: [wag.world.real.RealWorld]
    files:  # presence only
      - {path: real/singapore/tiles.json, sha256: null, size: null}

  - id: streetview-route-singapore
    kind: real
    description: |
      360-degree north-aligned panoramas along a user-supplied route through One-North (the
      paper's path is about 5 km), each assembled from Street View Static API views of one
      panorama (headings 0, 90, 180, 270, field of view 90, pitch 0: the band within about 35
      degrees of the horizon; --pitches 0,60,-60 gives nearly the whole sphere from 12 views);
      opens with the area as real:singapore, route ROUTE.
    source: |
      Google Street View Static API (metadata endpoint + views), fetched by wag with the user's
      API key.
    license: |
      Google Maps Platform Terms of Service (https://cloud.google.com/maps-platform/terms);
      do not redistribute.
    layout: |
      $WAG_DATA/real/singapore/routes/<route>/route.json (points: requested and snapped lat/lon,
      xy, pano id, date), meta/<k>.json, views/<k>_<heading>[_p<pitch>].jpg, pano/<k>.png
      (320 x 640 equirectangular, full sphere, north at column 0, black where no view sees).
    root: data
    required: false
    command: >-
      wag data fetch-panoramas singapore --route one-north.csv --spacing-m 50
      --key-env GOOGLE_MAPS_KEY
    used_by: [wag.world.real.RealWorld.route, wag.world.real.RealWorld.render_panorama]
    files:  # presence only
      - {path: real/singapore/routes/one-north/route.json, sha256: null, size: null}

  # ---- the synthetic worlds (generated on the fly: nothing to download) ----
  # Each world's file is a digest: the sha256 of the generator version followed by the raw
  # pixels of a few 64 px tiles and 64 x 256 panoramas (wag.world.digest.SAMPLES), so that an
  # accidental change of the generator is caught. A change meant to alter pixels bumps
  # GENERATOR_VERSION (wag/world/config.py), `generator:` below, and the lock:
  # wag data lock world-chicago world-singapore world-manhattan world-seattle world-sanfrancisco
  - id: world-chicago
    kind: synthetic
    description: |
      The synthetic Chicago of wag.world (generator wag-world-1.1, preset chicago, seed 0, default
      difficulty 1.0): 256 x 256 tiles of 60 m (15.36 km square, origin (0, 0) m, frame origin
      41.812 N, 87.724 W). The city of experiments C-1 to C-3. Digest: six tiles, four panoramas.
    source: "Generated on the fly by wag.world (load_world('chicago', seed=0)); no data."
    license: "Same as wag."
    layout: |
      In memory, rendered lazily in chunks of 16 x 16 tiles; reference gallery
      docs/gallery_chicago.png.
    root: repo
    required: true
    command: "wag world info chicago; wag world gallery chicago -o docs/gallery_chicago.png"
    used_by: [wag.world.load_world, wag train, wag embed, experiments C-1 C-2 C-3, notebooks, tests]
    extra:
      generator: wag-world-1.1
      preset: chicago
      seed: 0
      difficulty: 1.0
      extent_m: [0.0, 0.0, 15360.0, 15360.0]
      tiles: [256, 256]
      tile_m: 60.0

  - id: world-singapore
    kind: synthetic
    description: |
      The synthetic Singapore (One-North) of wag.world (generator wag-world-1.1, preset singapore,
      seed 0, default difficulty 1.0): 16 x 16 tiles of 90 m (1.44 km square, origin (0, 0) m,
      frame origin 1.2935 N, 103.7805 E). Digest: three tiles, two panoramas.
    source: "Generated on the fly by wag.world (load_world('singapore', seed=0)); no data."
    license: "Same as wag."
    layout: |
      In memory, rendered lazily in chunks of 8 x 8 tiles; reference gallery
      docs/gallery_singapore.png.
    root: repo
    required: true
    command: "wag world info singapore; wag world gallery singapore -o docs/gallery_singapore.png"
    used_by: [wag.world.load_world, experiments singapore, notebooks, tests]
    extra:
      generator: wag-world-1.1
      preset: singapore
      seed: 0
      difficulty: 1.0
      extent_m: [0.0, 0.0, 1440.0, 1440.0]
      tiles: [16, 16]
      tile_m: 90.0

  # The three training styles. Each is 128 x 128 tiles of 60 m (7.68 km square, origin (0, 0) m).
  # Training and validation use seeds 1000 and up only; seed 0 holds the style's test region for
  # retrieval. Digest: three tiles, two panoramas.
  - id: world-manhattan
    kind: synthetic
    description: |
      A training style of wag.world (generator wag-world-1.1, preset manhattan, seed 0, default
      difficulty 1.0): a dense high-rise grid: long 250 x 80 m blocks between wide avenues, towers
      wall to wall in the core, brick walk-ups, a 750 m x 3.2 km central park, a waterfront.
      Frame origin 40.700 N, 74.020 W.
    source: "Generated on the fly by wag.world (load_world('manhattan', seed=0)); no data."
    license: "Same as wag."
    layout: |
      In memory, rendered lazily in chunks of 16 x 16 tiles; reference gallery
      docs/gallery_manhattan.png.
    root: repo
    required: true
    command: "wag world info manhattan; wag world gallery manhattan -o docs/gallery_manhattan.png"
    used_by: [wag.world.load_world, wag train --styles, wag eval-retrieval, tests]
    extra:
      generator: wag-world-1.1
      preset: manhattan
      seed: 0
      difficulty: 1.0
      extent_m: [0.0, 0.0, 7680.0, 7680.0]
      tiles: [128, 128]
      tile_m: 60.0

  - id: world-seattle
    kind: synthetic
    description: |
      A training style of wag.world (generator wag-world-1.1, preset seattle, seed 0, default
      difficulty 1.0): curving irregular streets, a small core, detached shingled houses in wooded
      yards, forested greenbelts, a lake shore (the ground is flat: hills are not modelled).
      Frame origin 47.560 N, 122.420 W.
    source: "Generated on the fly by wag.world (load_world('seattle', seed=0)); no data."
    license: "Same as wag."
    layout: |
      In memory, rendered lazily in chunks of 16 x 16 tiles; reference gallery
      docs/gallery_seattle.png.
    root: repo
    required: true
    command: "wag world info seattle; wag world gallery seattle -o docs/gallery_seattle.png"
    used_by: [wag.world.load_world, wag train --styles, wag eval-retrieval, tests]
    extra:
      generator: wag-world-1.1
      preset: seattle
      seed: 0
      difficulty: 1.0
      extent_m: [0.0, 0.0, 7680.0, 7680.0]
      tiles: [128, 128]
      tile_m: 60.0

  - id: world-sanfrancisco
    kind: synthetic
    description: |
      A training style of wag.world (generator wag-world-1.1, preset sanfrancisco, seed 0, default
      difficulty 1.0): a straight grid of 160 x 75 m blocks of contiguous pastel row houses, a
      downtown, a 4 km x 600 m park, hardly a street tree (flat ground).
      Frame origin 37.700 N, 122.510 W.
    source: "Generated on the fly by wag.world (load_world('sanfrancisco', seed=0)); no data."
    license: "Same as wag."
    layout: |
      In memory, rendered lazily in chunks of 16 x 16 tiles; reference gallery
      docs/gallery_sanfrancisco.png.
    root: repo
    required: true
    command: >-
      wag world info sanfrancisco; wag world gallery sanfrancisco -o docs/gallery_sanfrancisco.png
    used_by: [wag.world.load_world, wag train --styles, wag eval-retrieval, tests]
    extra:
      generator: wag-world-1.1
      preset: sanfrancisco
      seed: 0
      difficulty: 1.0
      extent_m: [0.0, 0.0, 7680.0, 7680.0]
      tiles: [128, 128]
      tile_m: 60.0

  # ---- the shipped checkpoints ----
  # Each is one file wag/checkpoints/<name>.pt: a torch.save dict (format wag-siamese v1:
  # model_config, state_dict, payload_sha256, meta), trained in this repository on the synthetic
  # worlds (no external data or weights). The lock holds what each records of its training:
  # epochs, time, model, loss, the worlds one by one, the last validation, the retrieval numbers.
  # `python -m wag.nn.manifest_entries` (run by the make targets) writes a network's lock entry.
  - id: ckpt-seen-city-baseline
    kind: checkpoint
    description: |
      The seen-city reference, retired from the experiments: the binomial network trained on the
      default Chicago world itself (seed 0, its train and val regions), as shipped before the
      networks were trained on unseen worlds. On seed 0 it recognises a city it has seen; on any
      other seed it fails. Runs with it on seed 0 need --allow-train-world; wag diagnose compares
      it with the shipped networks.
    source: &trained >-
      Trained in this repository on the synthetic world (no external data or weights).
    license: &same Same as wag.
    layout: "wag/checkpoints/seen-city-baseline.pt (format wag-siamese v1)"
    root: repo
    required: false
    command: >-
      git checkout 225f58f && make checkpoints  # the commit that trained it; then rename to
      seen-city-baseline.pt
    used_by: &networks
      [wag.nn.load_checkpoint, wag embed, wag eval-retrieval, experiments, notebooks]

  - id: ckpt-seen-city-trinomial
    kind: checkpoint
    description: |
      The seen-city reference, retired from the experiments: the trinomial network trained on the
      default Chicago world itself (seed 0, its train and val regions), as shipped before the
      networks were trained on unseen worlds. On seed 0 it recognises a city it has seen; on any
      other seed it fails. Runs with it on seed 0 need --allow-train-world; wag diagnose compares
      it with the shipped networks.
    source: *trained
    license: *same
    layout: "wag/checkpoints/seen-city-trinomial.pt (format wag-siamese v1)"
    root: repo
    required: false
    command: >-
      git checkout 225f58f && make checkpoints  # the commit that trained it; then rename to
      seen-city-trinomial.pt
    used_by: *networks

  # ---- reference outputs: the galleries here, the tables and figures further down ----
  - id: reference-galleries
    kind: reference
    description: |
      Reference galleries of the synthetic worlds, the two experiment cities and the three
      training styles (overview with route and held-out regions, a zoomed district, eight
      aerial/panorama pairs).
    source: >-
      Rendered from the synthetic worlds (generator wag-world-1.1, seed 0) by `wag world gallery`.
    license: "Same as the repository (MIT); generated, no third-party imagery."
    layout: "docs/gallery_<preset>.png"
    root: repo
    required: true
    command: make galleries  # it re-records their checksums (wag data lock reference-galleries)
    used_by: [README.md, docs/synthetic-world.md]

  # Chicago's networks (make checkpoints: about 70 minutes on 2 shared cores).
  - id: ckpt-baseline
    kind: checkpoint
    description: |
      Siamese network (SAFA-style, small CPU backbone) trained from scratch with the binomial loss
      on positive pairs of 32 synthetic Chicago worlds (difficulty 0.6-1.4, one fresh aerial and
      ground capture per sample), never on an experiment world: the paper's VIGOR network without
      trinomial training.
    source: *trained
    license: *same
    layout: "wag/checkpoints/baseline.pt (format wag-siamese v1)"
    root: repo
    required: true
    command: >-
      make checkpoints  # = wag train baseline --out runs/train/baseline
      --export wag/checkpoints/baseline.pt
    used_by: *networks
    worlds: {train: chicago 1000-1031, validation: chicago 1900-1901}

  - id: ckpt-trinomial
    kind: checkpoint
    description: |
      The baseline network trained further with the trinomial loss (paper Eq. 1-2, Table
      loss_params) on positive and semi-positive pairs of the same training worlds: WAG's network.
      Serves Chicago and Singapore, as in the paper.
    source: *trained
    license: *same
    layout: "wag/checkpoints/trinomial.pt (format wag-siamese v1)"
    root: repo
    required: true
    command: >-
      make checkpoints  # = wag train trinomial --out runs/train/trinomial
      --set init=wag/checkpoints/baseline.pt --export wag/checkpoints/trinomial.pt
    used_by: *networks
    worlds: {train: chicago 1000-1031, validation: chicago 1900-1901}

  - id: ckpt-triplet
    kind: checkpoint
    description: |
      The loss ablation's soft-margin triplet network (VIGOR's loss), fine-tuned from the
      baseline on the trinomial schedule and the same training worlds.
    source: *trained
    license: *same
    layout: "wag/checkpoints/triplet.pt (format wag-siamese v1)"
    root: repo
    required: true
    command: >-
      make checkpoints  # = wag train triplet --out runs/train/triplet
      --set init=wag/checkpoints/baseline.pt --export wag/checkpoints/triplet.pt
    used_by: *networks
    worlds: {train: chicago 1000-1031, validation: chicago 1900-1901}

  - id: ckpt-infonce
    kind: checkpoint
    description: |
      The loss ablation's InfoNCE network, fine-tuned from the baseline on the trinomial schedule
      and the same training worlds.
    source: *trained
    license: *same
    layout: "wag/checkpoints/infonce.pt (format wag-siamese v1)"
    root: repo
    required: true
    command: >-
      make checkpoints  # = wag train infonce --out runs/train/infonce
      --set init=wag/checkpoints/baseline.pt --export wag/checkpoints/infonce.pt
    used_by: *networks
    worlds: {train: chicago 1000-1031, validation: chicago 1900-1901}

  - id: measurement-fits
    kind: checkpoint
    description: |
      Maximum-likelihood measurement-model parameters of the shipped networks on 600 validation
      pairs (positive and semi-positive) of their validation worlds, never an experiment world:
      beta of the exponential model (Eq. 3) and sigma of the Gaussian (Eq. 4; the paper sets
      0.1). Chicago's networks are fitted on Chicago worlds 1900-1901, the multi-style networks
      on world 1900 of each of their styles, the seen-city networks on the default world's
      validation region. Keyed by checkpoint sha256: a retrained network's fit replaces its
      predecessor's. The values are in the file and in docs/table_measurement_fit.md.
    source: >-
      Fitted in this repository by `wag fit-measurement` on each network's validation worlds.
    license: "Same as the repository (MIT)."
    layout: |
      wag/system/measurement_fits.json: checkpoint sha256 -> {beta, sigma, n_pairs, worlds,
      world_key, ...}
    root: repo
    required: true
    command: make checkpoints
    used_by: [wag run, wag demo, baseline system (beta)]

  - id: reference-styles
    kind: reference
    description: |
      VIGOR's same-area and cross-area protocols on the synthetic city styles: R@1, R@10 and
      median rank of the shipped networks (Chicago's pair, the four-style pair, the cross-area
      pair) on the test region of every style's unseen world 0 and on all of Singapore,
      positives and semi-positives.
    source: "wag eval-styles over the shipped checkpoints (500 queries of each kind, query seed 0)."
    license: "Same as the repository (MIT); generated."
    layout: "docs/vigor_protocols.md (Markdown table)"
    root: repo
    required: true
    command: make table-styles  # it re-records its checksum (wag data lock reference-styles)
    used_by: [README.md, docs/results/vigor-protocols.md, notebooks/04_singapore.ipynb]

  - id: reference-styles-pose
    kind: reference
    description: |
      The same protocols for the pose-aware networks (the 90-degree one with its camera, both
      with a 72-degree one): R@1 over (tile, heading) and over tiles, the median tile rank, the
      best match's heading error and the own tile's best bin, with chance rows.
    source: "wag eval-styles (500 queries of each kind, query seed 0)."
    license: "Same as the repository (MIT); generated."
    layout: "docs/vigor_protocols_pose.md, docs/vigor_protocols_pose_cross.md (72-degree camera)"
    root: repo
    required: true
    command: make table-styles-pose  # re-records its checksum (wag data lock reference-styles-pose)
    used_by: [docs/results/limited-fov.md]

  # The multi-style networks (make checkpoints STYLES=... NAME=...): the four-style pair serves
  # Singapore; the cross-area pair follows VIGOR's cross-area protocol. 512 pairs a world.
  - id: ckpt-multi-baseline
    kind: checkpoint
    description: |
      Siamese network trained from scratch with the binomial loss on positive pairs of 64
      synthetic worlds of four city styles (16 of each, difficulty 0.6-1.4), validated on one
      world of each style; never on an experiment world nor on Singapore. Singapore's baseline.
    source: *trained
    license: *same
    layout: "wag/checkpoints/multi-baseline.pt (format wag-siamese v1)"
    root: repo
    required: true
    command: >-
      make checkpoints STYLES=manhattan,seattle,sanfrancisco,chicago SEEDS=1000-1015 NAME=multi
      # = wag train baseline --styles manhattan,seattle,sanfrancisco,chicago
      --world-seeds 1000-1015 --out runs/train/multi-baseline
      --export wag/checkpoints/multi-baseline.pt
    used_by: *networks
    worlds:
      train: manhattan, seattle, sanfrancisco, chicago 1000-1015
      validation: manhattan, seattle, sanfrancisco, chicago 1900

  - id: ckpt-multi-trinomial
    kind: checkpoint
    description: |
      multi-baseline trained further with the trinomial loss (paper Eq. 1-2) on positive and
      semi-positive pairs of the same four-style worlds: WAG's network in Singapore.
    source: *trained
    license: *same
    layout: "wag/checkpoints/multi-trinomial.pt (format wag-siamese v1)"
    root: repo
    required: true
    command: >-
      make checkpoints STYLES=manhattan,seattle,sanfrancisco,chicago SEEDS=1000-1015 NAME=multi
      # = wag train trinomial --styles manhattan,seattle,sanfrancisco,chicago
      --world-seeds 1000-1015 --out runs/train/multi-trinomial
      --set init=wag/checkpoints/multi-baseline.pt --export wag/checkpoints/multi-trinomial.pt
    used_by: *networks
    worlds:
      train: manhattan, seattle, sanfrancisco, chicago 1000-1015
      validation: manhattan, seattle, sanfrancisco, chicago 1900

  - id: ckpt-cross-baseline
    kind: checkpoint
    description: |
      VIGOR's cross-area protocol: the binomial network trained on two styles only (8 worlds of
      each), validated on one world of each; sanfrancisco, chicago and Singapore are unseen
      styles for it.
    source: *trained
    license: *same
    layout: "wag/checkpoints/cross-baseline.pt (format wag-siamese v1)"
    root: repo
    required: true
    command: >-
      make checkpoints STYLES=manhattan,seattle SEEDS=1000-1007 NAME=cross
      # = wag train baseline --styles manhattan,seattle --world-seeds 1000-1007
      --out runs/train/cross-baseline --export wag/checkpoints/cross-baseline.pt
    used_by: *networks
    worlds:
      train: manhattan, seattle 1000-1007
      validation: manhattan, seattle 1900

  - id: ckpt-cross-trinomial
    kind: checkpoint
    description: |
      cross-baseline trained further with the trinomial loss on the same two styles (VIGOR's
      cross-area protocol).
    source: *trained
    license: *same
    layout: "wag/checkpoints/cross-trinomial.pt (format wag-siamese v1)"
    root: repo
    required: true
    command: >-
      make checkpoints STYLES=manhattan,seattle SEEDS=1000-1007 NAME=cross
      # = wag train trinomial --styles manhattan,seattle --world-seeds 1000-1007
      --out runs/train/cross-trinomial --set init=wag/checkpoints/cross-baseline.pt
      --export wag/checkpoints/cross-trinomial.pt
    used_by: *networks
    worlds:
      train: manhattan, seattle 1000-1007
      validation: manhattan, seattle 1900

  - id: ckpt-rewag-fov90
    kind: checkpoint
    description: |
      The pose-aware network for a 90-degree forward camera (ReWAG's setting): a polar
      aerial branch giving 16 heading bins a tile from one backbone pass, a pinhole ground branch;
      trained with the trinomial loss on the four styles' cached pairs seen through the camera at
      random headings (the neighbouring bins semi-positives), its backbones started from
      multi-trinomial's. Its fit (sigma, beta) is in measurement-fits.
    source: *trained
    license: *same
    layout: "wag/checkpoints/rewag-fov90.pt (format wag-siamese v1, model_config kind pose)"
    root: repo
    required: true
    command: >-
      wag train pose --camera fov90 --styles manhattan,seattle,sanfrancisco,chicago
      --set optim.epochs=10 --out runs/train/pose-fov90
      --export wag/checkpoints/rewag-fov90.pt && wag fit-measurement rewag-fov90 --ship
    used_by: *networks
    worlds:
      train: manhattan, seattle, sanfrancisco, chicago 1000-1015
      validation: manhattan, seattle, sanfrancisco, chicago 1900

  - id: ckpt-rewag-fov60-100-cross
    kind: checkpoint
    description: |
      The cross-style pose-aware network (ReWAG's unseen-city test): a field of view drawn from
      60-100 degrees per sample, three styles only (Chicago unseen), from cross-trinomial's.
    source: *trained
    license: *same
    layout: "wag/checkpoints/rewag-fov60-100-cross.pt (format wag-siamese v1, kind pose)"
    root: repo
    required: true
    command: >-
      wag train pose --camera fov60-100 --styles manhattan,seattle,sanfrancisco
      --set optim.epochs=10 --set init=cross-trinomial --out runs/train/pose-fov60-100-cross
      --export wag/checkpoints/rewag-fov60-100-cross.pt
      && wag fit-measurement rewag-fov60-100-cross --ship
    used_by: *networks
    worlds:
      train: manhattan, seattle, sanfrancisco 1000-1015
      validation: manhattan, seattle, sanfrancisco 1900

  - id: ckpt-multi-triplet
    kind: checkpoint
    description: |
      multi-baseline trained further with the soft-margin triplet loss on the same four-style
      worlds (the schedule of Chicago's triplet network): the network of Singapore's fine stage
      (wag-fine), whose similarity peaks at the agent; its fine sigma is fitted on the four
      styles' validation worlds.
    source: *trained
    license: *same
    layout: "wag/checkpoints/multi-triplet.pt (format wag-siamese v1)"
    root: repo
    required: true
    command: >-
      make fine-checkpoint  # = wag train triplet --styles manhattan,seattle,sanfrancisco,chicago
      --world-seeds 1000-1015 --out runs/train/multi-triplet --set init=multi-baseline
      --export wag/checkpoints/multi-triplet.pt
    used_by: *networks
    worlds:
      train: manhattan, seattle, sanfrancisco, chicago 1000-1015
      validation: manhattan, seattle, sanfrancisco, chicago 1900

  - id: reference-figures
    kind: reference
    description: |
      Reference set of the paper's figures and tables reproduced from the project's own full runs
      (10 seeds per experiment, shipped checkpoints), shown in the README and the documentation
      and compared against by readers of the notebooks.
    source: |
      wag figures in full mode over runs/ from `wag run all --system all --seeds 0-9`, published
      as small palette PNGs and Markdown tables (the lock's list of files is the published set).
    license: "Same as the repository (MIT); generated, no third-party imagery."
    layout: "docs/fig_<paper figure>.png and docs/table_<paper table>.md"
    root: repo
    required: true
    command: >-
      wag run all --system all --seeds 0-9 --no-rerun && wag figures -o reports --runs-dir runs
      --no-train --publish docs
    used_by: [README.md, docs/results/, notebooks/]
