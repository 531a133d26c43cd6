/**
 * @module loading
 * The loading indicator: a progress bar while tiles load ("Loading tiles 7 / 12").
 */

/** Counts tile loads across several sources and draws the progress. */
export class LoadingIndicator {
  /** @param {HTMLElement} element  Holds a `<progress>` and a `<span>`. */
  constructor(element) {
    this.element = element;
    this.bar = /** @type {HTMLProgressElement} */ (element.querySelector('progress'));
    this.text = /** @type {HTMLElement} */ (element.querySelector('span'));
    this.started = 0;
    this.ended = 0;
    /** @type {Set<string>} Other pending jobs ("traverse", ...). */
    this.jobs = new Set();
    /** @type {string} What the element shows now. */
    this.shown_ = '';
    this.draw();
  }

  /**
   * Watch a tile source's load events.
   * @param {import('ol/source/Tile.js').default} source
   */
  watch(source) {
    source.on('tileloadstart', () => {
      this.started++;
      this.draw();
    });
    const end = () => {
      this.ended++;
      if (this.ended >= this.started) {
        this.started = this.ended = 0;
      }
      this.draw();
    };
    source.on('tileloadend', end);
    source.on('tileloaderror', end);
  }

  /**
   * Mark a named job running (true) or done (false).
   * @param {string} name
   * @param {boolean} running
   */
  job(name, running) {
    if (running) {
      this.jobs.add(name);
    } else {
      this.jobs.delete(name);
    }
    this.draw();
  }

  /** True while anything loads. */
  get busy() {
    return this.started > this.ended || this.jobs.size > 0;
  }

  /**
   * Show the state; the DOM is touched only when it changed (this runs on every map frame,
   * and each DOM write would cost the page a style, layout and paint pass).
   */
  draw() {
    const parts = [];
    if (this.started > this.ended) {
      parts.push(`Loading tiles ${this.ended} / ${this.started}`);
    }
    for (const j of this.jobs) {
      parts.push(`Loading ${j}`);
    }
    const text = parts.join(' · ');
    const busy = this.busy;
    const key = `${busy}|${this.started}|${this.ended}|${text}`;
    if (key === this.shown_) {
      return;
    }
    this.shown_ = key;
    this.element.hidden = !busy;
    this.element.dataset.busy = String(busy);
    this.bar.max = Math.max(1, this.started);
    this.bar.value = this.ended;
    this.text.textContent = text;
  }
}
