# The reference site: `make docs` (or `mkdocs build --strict -d out/site`); `make test` builds
# it strictly, so a broken link or anchor fails the suite. No `nav:` on purpose: every page
# under docs/ is picked up (pages added later appear without editing this file).
site_name: omnistereo
site_description: Design, rendering, calibration and datasets for catadioptric omni-camera rigs
docs_dir: docs
site_dir: out/site
use_directory_urls: false   # pages link to page.html: the site reads from file:// too
theme:
  name: readthedocs
  navigation_depth: 2
  highlightjs: false         # no CDN: the site works offline, from file:// too
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - fenced_code
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
  not_found: warn
