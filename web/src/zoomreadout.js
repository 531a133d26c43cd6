/**
 * @module zoomreadout
 * The zoom level in the upper right as a percentage (paper II).  100 % is one basemap pixel per
 * screen pixel.  Click it to type an exact percentage: Enter applies, Escape cancels.
 */
import Control from 'ol/control/Control.js';
import { percentFromResolution, resolutionFromPercent, parsePercent, clampPercent } from './zoom.js';
import { formatPercent } from './format.js';

/** The zoom readout control. */
export class ZoomReadout extends Control {
  /**
   * @param {{fullResolution: number}} options  `fullResolution`: metres per pixel at 100 %.
   */
  constructor(options) {
    const element = document.createElement('div');
    element.className = 'rm-zoom ol-unselectable ol-control';
    super({ element });
    /** @type {number} */
    this.fullResolution = options.fullResolution;
    this.label = document.createElement('button');
    this.label.type = 'button';
    this.label.className = 'rm-zoom-label';
    this.label.title = 'Zoom (100 % = one basemap pixel per screen pixel); click to type one';
    this.input = document.createElement('input');
    this.input.type = 'text';
    this.input.className = 'rm-zoom-input';
    this.input.hidden = true;
    this.input.setAttribute('aria-label', 'Zoom percentage');
    element.append(this.label, this.input);
    this.label.addEventListener('click', () => this.edit());
    this.input.addEventListener('keydown', (e) => {
      e.stopPropagation();
      if (e.key === 'Enter') {
        this.commit();
      } else if (e.key === 'Escape') {
        this.close();
      }
    });
    this.input.addEventListener('blur', () => this.close());
    /** @type {import('ol/events.js').EventsKey | null} */
    this.key_ = null;
  }

  /** @param {import('ol/Map.js').default | null} map */
  setMap(map) {
    super.setMap(map);
    if (map) {
      const view = map.getView();
      view.on('change:resolution', () => this.update());
      this.update();
    }
  }

  /** The view's zoom in percent. */
  get percent() {
    const res = this.getMap()?.getView().getResolution();
    return res ? percentFromResolution(res, this.fullResolution) : NaN;
  }

  /** Redraw the label. */
  update() {
    this.label.textContent = formatPercent(this.percent);
  }

  /** Open the text field. */
  edit() {
    this.input.value = String(Number(this.percent.toPrecision(4)));
    this.label.hidden = true;
    this.input.hidden = false;
    this.input.focus();
    this.input.select();
  }

  /** Apply what was typed (invalid text: the field turns red and stays open). */
  commit() {
    const p = parsePercent(this.input.value);
    const view = this.getMap()?.getView();
    if (p === null || !view) {
      this.input.classList.add('rm-invalid');
      return;
    }
    const minP = percentFromResolution(view.getMaxResolution(), this.fullResolution);
    const maxP = percentFromResolution(view.getMinResolution(), this.fullResolution);
    view.setResolution(resolutionFromPercent(clampPercent(p, minP, maxP), this.fullResolution));
    this.close();
  }

  /** Close the text field without applying. */
  close() {
    this.input.classList.remove('rm-invalid');
    this.input.hidden = true;
    this.label.hidden = false;
    this.update();
  }
}
